//! Shader source assembly and the loop-iteration budget.

use crate::model::Real;

pub const PHYSICS_WGSL: &str = include_str!("../../shaders/physics.wgsl");
pub const INTEGRATE_WGSL: &str = include_str!("../../shaders/integrate.wgsl");

/// The full kernel source for one precision: a two-line header fixing `real`,
/// then the physics, then the integrator.
pub fn source<R: Real>() -> String {
    let max = if R::WGSL == "f32" {
        "3.40282346638528859812e38"
    } else {
        "1.7976931348623157e308"
    };
    format!(
        "alias real = {};\nconst REAL_MAX: real = {max};\n{PHYSICS_WGSL}\n{INTEGRATE_WGSL}",
        R::WGSL
    )
}

/// Mesa's llvmpipe/lavapipe stop an invocation silently after 65,535 loop
/// iterations in total, all loops counted, nested ones included
/// (GPU-NOTES.md). A dispatch stays below this, leaving room for the loop
/// entries and exits that may be counted too.
pub const LOOP_CAP: u64 = 65_535;
pub const LOOP_BUDGET: u64 = 60_000;

/// Loop iterations one sample costs in `integrate`, as lavapipe counts them.
/// Measured by bisecting the largest chunk that still completes
/// (examples/capprobe.rs, Mesa 22.3.6): every loop costs its iterations plus
/// one for the exit test, so the sample loop and the substep loop cost
/// 2 + substeps (exactly 3.000 and 4.000 at 1 and 2 substeps); each fourier30
/// series costs ~32.7 (its 29 steps, the exit, the rest not documented), and
/// there are 4 per substep plus one for the forces at the sample. Counted
/// here as 34, and the budget leaves another 8%.
pub fn loop_iterations_per_sample(substeps: u32, fourier: bool) -> u64 {
    let s = substeps as u64;
    2 + s + if fourier { 34 * (4 * s + 1) } else { 0 }
}

/// The largest samples-per-dispatch that stays within the budget (0: not
/// even one sample fits, the substeps must come down).
pub fn max_chunk(substeps: u32, fourier: bool) -> u32 {
    (LOOP_BUDGET / loop_iterations_per_sample(substeps, fourier)).min(u32::MAX as u64) as u32
}
