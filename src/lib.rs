//! gearlube-gpu: nonlinear dynamics of lubricated spur-gear pairs, many
//! operating points at once on the GPU, validated against CPU solvers.
//!
//! Four concerns, each in its own module: the model (`model`), the steppers
//! (`solver` on the CPU, `gpu` for the WGSL kernel), the schedule of operating
//! points (`schedule`) and what is reported (`report`).

pub mod model;
pub mod config;
pub mod gpu;
pub mod solver;
