//! Shader source assembly and the loop-iteration budget.

use crate::model::Real;

pub const PHYSICS_WGSL: &str = include_str!("../../shaders/physics.wgsl");
pub const INTEGRATE_WGSL: &str = include_str!("../../shaders/integrate.wgsl");

/// The full kernel source for one precision: a three-line header fixing
/// `real` (and with it `WIDE`, as `Real::WIDE`), then the physics, then the
/// integrator.
pub fn source<R: Real>() -> String {
    let max = if R::WGSL == "f32" {
        "3.40282346638528859812e38"
    } else {
        "1.7976931348623157e308"
    };
    format!(
        "alias real = {};\nconst REAL_MAX: real = {max};\nconst WIDE: bool = {};\n{PHYSICS_WGSL}\n{INTEGRATE_WGSL}",
        R::WGSL,
        R::WIDE
    )
}

/// Mesa's llvmpipe/lavapipe stop an invocation silently after 65,535 loop
/// iterations in total, all loops counted, nested ones included
/// (GPU-NOTES.md). A dispatch stays below this, leaving room for the loop
/// entries and exits that may be counted too.
pub const LOOP_CAP: u64 = 65_535;
pub const LOOP_BUDGET: u64 = 60_000;

/// GEARLUBE_UNSAFE_CHUNK set: chunks past the budget are let through, for
/// examples/capprobe.rs (which measures the cap) and the test of the guard
/// that turns an instance the driver stopped short into an error.
pub fn chunk_cap_bypassed() -> bool {
    std::env::var_os("GEARLUBE_UNSAFE_CHUNK").is_some()
}

/// Loop iterations one sample costs in `integrate`, as lavapipe counts them.
/// Measured by bisecting the largest chunk that still completes
/// (examples/capprobe.rs, Mesa 22.3.6): every loop costs its iterations plus
/// one for the exit test, so the sample loop and the substep loop cost
/// 2 + substeps (exactly 3.000 and 4.000 at 1 and 2 substeps). The fourier30
/// series is unrolled in the kernel (with a loop it cost ~33 per call and
/// slowed every profile 3-4x), so `_fourier` no longer adds anything; it
/// stays in the signature so callers need not know.
pub fn loop_iterations_per_sample(substeps: u32, _fourier: bool) -> u64 {
    2 + substeps as u64
}

/// Loop iterations of one dispatch of `chunk` samples: the samples, plus the
/// segment loop (an iteration and the two inner loops' exit tests per
/// segment, at most two segments per operating point and one more at each
/// end). `samples_per_point` = discard + average.
pub fn loop_iterations(chunk: u32, substeps: u32, fourier: bool, samples_per_point: u32) -> u64 {
    let segments = 2 * (chunk as u64).div_ceil(samples_per_point.max(1) as u64) + 2;
    chunk as u64 * loop_iterations_per_sample(substeps, fourier) + 3 * segments
}

/// The largest samples-per-dispatch that stays within the budget (0: not
/// even one sample fits, the substeps must come down).
pub fn max_chunk(substeps: u32, fourier: bool, samples_per_point: u32) -> u32 {
    let mut c = (LOOP_BUDGET / loop_iterations_per_sample(substeps, fourier)) as u32;
    while c > 0 && loop_iterations(c, substeps, fourier, samples_per_point) > LOOP_BUDGET {
        c -= (c / 64).max(1);
    }
    c
}
