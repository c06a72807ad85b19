//! The seam under the commands: integrate given lanes from given states for
//! the run's window and hand back, for each, its points and where it ended,
//! on either backend. A multi-round driver (shooting, continuation, a
//! second window from where the first ended) calls this once per round with
//! the kernels compiled once.

use super::cpu::run_cpu_all;
use super::*;

/// What one task (a lane) hands back: a point per speed and where it ended,
/// the last sample's state and clock (None when it diverged).
///
/// A task started from `end` goes on where this one stopped. Sample-locked,
/// a step ends on every sample, so two tasks are bit for bit the one task of
/// the whole window. Mesh-locked, the integration runs up to a step ahead of
/// its samples and `end` is the sample read off the step's Hermite, so a
/// task started from it goes on as a sweep's next speed does (from the last
/// sample), not as the step past it would have.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TaskOut {
    pub points: Vec<Point<f64>>,
    pub end: Option<Start<f64>>,
}

/// A round integrated: the outputs in task order, the substeps warnings for
/// the caller to show (nothing here prints), what the legs counted.
#[derive(Clone, Debug, Default)]
pub struct Integrated {
    pub tasks: Vec<TaskOut>,
    pub warnings: Vec<String>,
    pub legs: crate::stepping::events::LegCounts,
}

/// Integrates `tasks` under `sim` (window, stepping, diagnostics) on the
/// GPU when `gpu` holds it and its compiled kernels, else on the CPU path;
/// the end states are read back on both. `stop()` true ends the round with
/// `stop::Interrupted`.
pub fn integrate(
    tasks: &[Lane],
    sim: &Simulation,
    gpu: Option<(&Gpu, &Kernels)>,
    progress: Progress,
    stop: &(dyn Fn() -> bool + Sync),
) -> Result<Integrated> {
    integrate_with(tasks, None, sim, gpu, progress, stop)
}

/// The averaging windows of periodic orbits (`branches`' stable points),
/// task j started at its fixed point at ψ = 0 on one speed, its orbit
/// `periods[j]` cycles long. The GPU integrates each window through; the
/// CPU path integrates one period and reads the rest of the window off its
/// legs (`stepping::mesh_locked::MeshLocked::with_replay`), which the
/// map's exact periodicity makes the same window to the orbit's residual.
pub fn integrate_orbit_windows(
    tasks: &[Lane],
    periods: &[u32],
    sim: &Simulation,
    gpu: Option<(&Gpu, &Kernels)>,
    progress: Progress,
    stop: &(dyn Fn() -> bool + Sync),
) -> Result<Integrated> {
    assert_eq!(tasks.len(), periods.len(), "a period per task");
    integrate_with(tasks, Some(periods), sim, gpu, progress, stop)
}

fn integrate_with(
    tasks: &[Lane],
    periods: Option<&[u32]>,
    sim: &Simulation,
    gpu: Option<(&Gpu, &Kernels)>,
    progress: Progress,
    stop: &(dyn Fn() -> bool + Sync),
) -> Result<Integrated> {
    let (substeps, _, warnings) = plan_substeps(tasks, sim);
    let mut tally = Tally::default();
    let out = match gpu {
        Some((g, k)) => run_gpu(
            g, k, tasks, &substeps, sim, progress, stop, &mut tally, true,
        )?,
        None => {
            let (out, legs) = run_cpu_all(tasks, &substeps, sim, periods, progress, stop)?;
            tally.legs += legs;
            out
        }
    };
    Ok(Integrated {
        tasks: out,
        warnings,
        legs: tally.legs,
    })
}
