//! gearlube-gpu: nonlinear dynamics of lubricated spur-gear pairs, many
//! operating points at once on the GPU, validated against CPU solvers.
//!
//! Four concerns, each in its own module: the model (`model`), the steppers
//! (`solver` on the CPU, `gpu` for the WGSL kernel), the schedule of operating
//! points (`schedule`) and what is reported (`report`).

// `!(x > 0.0)` is how this crate says "not positive, or NaN": validation and
// step control must reject NaN, which `x <= 0.0` would let through.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod api;
pub mod basins;
pub mod bench;
pub mod branches;
pub mod branches_command;
pub mod check;
pub mod cli;
pub mod config;
pub mod engine;
pub mod gpu;
pub mod job;
pub mod knobs;
pub mod model;
pub mod observe;
pub mod orbit;
pub mod orbit_command;
pub mod report;
pub mod schedule;
pub mod session;
pub mod solver;
pub mod stepping;
pub mod stop;
pub mod trace;
