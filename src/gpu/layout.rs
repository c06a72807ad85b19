//! Buffer elements that only the GPU path needs; the physics ones (`Params`,
//! `Speed`, `Forces`, `Acc`, `Metrics`) live with their CPU twins.

use crate::model::Real;
use crate::solver::reduce::Acc;

/// Uniform of `integrate`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
pub struct RunUniform {
    // `discard` is a WGSL keyword
    pub n_discard: u32,
    pub n_average: u32,
    pub substeps: u32,
    pub chunk: u32,
    pub n_instances: u32,
    pub _p: [u32; 3],
}

pub const LANE_RUNNING: u32 = 0;
pub const LANE_DONE: u32 = 1;
pub const LANE_DIVERGED: u32 = 2;

/// Per-instance state kept on the GPU between dispatches.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
pub struct GpuState<R> {
    pub e: R,
    pub v: R,
    pub acc: Acc<R>,
    pub psi: u32,
    /// the phase's fraction below one unit (`Speed`)
    pub psi_frac: u32,
    pub _pad: u32,
    pub sample: u32,
    pub speed_k: u32,
    pub lane: u32,
}

// SAFETY: repr(C); 2 reals, an Acc (13 reals + 2 u32, size a multiple of 8),
// 6 u32: no padding for f32 or f64 (layout tests); R sealed to f32/f64.
unsafe impl<R: Real> bytemuck::Zeroable for GpuState<R> {}
unsafe impl<R: Real> bytemuck::Pod for GpuState<R> {}

/// A state at which the `probe` entry point evaluates the forces.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
pub struct Probe<R> {
    pub e: R,
    pub v: R,
    pub omega_p: R,
    pub psi: u32,
    pub instance: u32,
}

// SAFETY: 3 reals + 2 u32 = 32 bytes in f64 (no padding), 20 in f32.
unsafe impl<R: Real> bytemuck::Zeroable for Probe<R> {}
unsafe impl<R: Real> bytemuck::Pod for Probe<R> {}
