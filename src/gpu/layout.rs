//! Buffer elements that only the GPU path needs; the physics ones (`Params`,
//! `Speed`, `Forces`) and the observers' (`Acc`, `Metrics`, `OrderAcc`) live
//! with their CPU twins.

use crate::model::Real;
use crate::observe::moments::Acc;
use crate::solver::Start;
use crate::stepping::Stepping;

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
    /// section slots per row (0: none)
    pub n_points: u32,
    /// the Lyapunov offset d0 as f32 bits (`lyapunov::offset_bits`)
    pub d0_bits: u32,
    /// loop iterations a dispatch may take (`runner::Budget`; u32::MAX: none
    /// counted) and the most one sample can take
    /// (`shader::loop_iterations_per_sample`)
    pub budget: u32,
    pub sample_cost: u32,
    pub _p0: u32,
    pub _p1: u32,
    pub _p2: u32,
}

/// The batch's counters (integrate.wgsl `counters`), their indices: steps
/// that reached the crossing cap, legs of no time, lanes finished, the
/// fewest samples a running lane has done (as u32::MAX minus them, the last
/// dispatch's), lane loops the driver cut short, running lanes that took no
/// sample in a dispatch.
pub const COUNTER_CAPPED_STEPS: u32 = 0;
pub const COUNTER_ZERO_TIME_LEGS: u32 = 1;
pub const COUNTER_LANES_FINISHED: u32 = 2;
pub const COUNTER_FEWEST_SAMPLES: u32 = 3;
pub const COUNTER_DRIVER_CUTS: u32 = 4;
pub const COUNTER_STALLED: u32 = 5;
pub const COUNTERS: usize = 6;

pub const LANE_RUNNING: u32 = 0;
pub const LANE_DONE: u32 = 1;
pub const LANE_DIVERGED: u32 = 2;

/// Per-instance state kept on the GPU between dispatches (the fields of
/// `solver::lane` and the mesh-locked stepper's integration state).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
pub struct GpuState<R> {
    pub e: R,
    pub v: R,
    pub a: R,
    /// the Lyapunov shadow (`observe::lyapunov::Shadow`; `a` always valid)
    pub sh_e: R,
    pub sh_v: R,
    pub sh_a: R,
    pub sh_sum: R,
    /// mesh-locked: instance and shadow where both were last known at one
    /// time (the window's last partial cycle)
    pub mk_e: R,
    pub mk_v: R,
    pub mk_sh_e: R,
    pub mk_sh_v: R,
    /// the legs' time into the step and their redo targets'
    pub tau: R,
    pub tgt_tau: R,
    pub sh_tau: R,
    pub sh_tgt_tau: R,
    pub acc: Acc<R>,
    pub psi: u32,
    pub psi_frac: u32,
    pub cycles: u32,
    pub s_psi: u32,
    pub s_cycles: u32,
    pub pc_k: u32,
    pub pc_u0: u32,
    pub pc_end: u32,
    pub pc_n: u32,
    pub pc_inc: u32,
    pub pc_j: u32,
    pub planned: u32,
    pub sec_count: u32,
    pub sample: u32,
    pub speed_k: u32,
    pub lane: u32,
    /// the shadow runs (the averaging window of a point has started)
    pub sh_on: u32,
    /// the instance's and the shadow's legs through their step
    /// (`stepping::events::Traj`)
    pub region: u32,
    pub q: u32,
    pub tgt: u32,
    pub next: u32,
    pub n: u32,
    pub sh_region: u32,
    pub sh_q: u32,
    pub sh_tgt: u32,
    pub sh_next: u32,
    pub sh_n: u32,
    pub _pad: u32,
}

impl<R: Real> GpuState<R> {
    /// Where a finished lane is, as `solver::run_lane_observed` hands it
    /// back: the last sample's state and the sample clock (mesh-locked
    /// keeps that clock apart from the integration's; the kernel sets the
    /// state to the sample when a point ends). None: the lane diverged (or
    /// did not finish).
    pub fn end(&self, stepping: Stepping) -> Option<Start<R>> {
        if self.lane != LANE_DONE {
            return None;
        }
        let (psi, cycles) = match stepping {
            Stepping::SampleLocked => (self.psi, self.cycles),
            Stepping::MeshLocked => (self.s_psi, self.s_cycles),
        };
        Some(Start {
            e: self.e,
            v: self.v,
            psi,
            frac: self.psi_frac,
            cycles,
        })
    }
}

// SAFETY: repr(C); 15 reals, an Acc (14 reals + 2 u32, size a multiple of
// 8), 28 u32: no padding for f32 or f64 (layout tests); R sealed to f32/f64.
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

/// A step's Hermite data at which the `crossing_probe` entry point finds
/// the first crossing out of `region` (`stepping::events::crossing`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
pub struct CrossingProbe<R> {
    pub e0: R,
    pub v0: R,
    pub e1: R,
    pub v1: R,
    pub h: R,
    pub region: u32,
    pub instance: u32,
}

// SAFETY: f32: 5 × 4 + 8 = 28 bytes, align 4; f64: 5 × 8 + 8 = 48, align
// 8: no padding.
unsafe impl<R: Real> bytemuck::Zeroable for CrossingProbe<R> {}
unsafe impl<R: Real> bytemuck::Pod for CrossingProbe<R> {}

/// One sample fed to the `orders_probe` entry point: s = e − e_ref, the
/// sample's phase and cycles.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
pub struct OrderSample<R> {
    pub s: R,
    pub psi: u32,
    pub cycles: u32,
}

// SAFETY: f32: 4 + 8 = 12 bytes, align 4; f64: 8 + 8 = 16, align 8: no padding.
unsafe impl<R: Real> bytemuck::Zeroable for OrderSample<R> {}
unsafe impl<R: Real> bytemuck::Pod for OrderSample<R> {}
