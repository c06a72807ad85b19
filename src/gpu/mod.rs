//! The GPU path: adapter choice, the WGSL kernel, chunked dispatch.

pub mod context;
pub mod flops;
pub mod layout;
pub mod runner;
pub mod shader;

pub use context::{AdapterDesc, Gpu};
pub use runner::{
    Batch, BatchOut, Budget, Kernel, Variant, crossing_probe, orders_probe, probe, run_batch,
};
