//! The CPU path: the f64 twin of the kernel, lanes in parallel (rayon),
//! each lane handed on as it finishes.

use super::*;

/// CPU path: f64 RK4 of the configured scheme with the chosen substeps,
/// lanes in parallel.
pub fn run_cpu(
    lanes: &[Lane],
    substeps: &[u32],
    sim: &Simulation,
    progress: Progress,
) -> Result<Vec<Vec<Point<f64>>>> {
    let (out, _) = run_cpu_all(lanes, substeps, sim, None, progress, &|| false)?;
    Ok(out.into_iter().map(|t| t.points).collect())
}
/// Every lane's output in lane order and the steps that met the crossing
/// cap; a stop before every lane ran is `stop::Interrupted`. `periods`: the
/// lanes are periodic orbits' windows (`run_cpu_stepped`).
pub(super) fn run_cpu_all(
    lanes: &[Lane],
    substeps: &[u32],
    sim: &Simulation,
    periods: Option<&[u32]>,
    progress: Progress,
    stop: &(dyn Fn() -> bool + Sync),
) -> Result<(Vec<TaskOut>, crate::stepping::events::LegCounts)> {
    let kept: Vec<Mutex<Option<TaskOut>>> = lanes.iter().map(|_| Mutex::default()).collect();
    let capped = run_cpu_stepped(lanes, substeps, sim, periods, progress, stop, &|j, t| {
        *kept[j].lock().expect("no panic holds it") = Some(t);
        Ok(())
    })?;
    let out: Option<Vec<TaskOut>> = kept
        .into_iter()
        .map(|m| m.into_inner().expect("no panic holds it"))
        .collect();
    // a stop leaves lanes unstarted
    Ok((out.ok_or(crate::stop::Interrupted)?, capped))
}
/// The CPU path lane by lane: `each(j, out)` as lane j finishes, so a
/// checkpoint keeps every finished lane; after `stop()` no further lane
/// starts (the CPU's chunk is a lane). Returns what the legs counted (the
/// steps that reached `stepping::events::CROSSING_CAP`, legs of no time).
pub fn run_cpu_each(
    lanes: &[Lane],
    substeps: &[u32],
    sim: &Simulation,
    progress: Progress,
    stop: &(dyn Fn() -> bool + Sync),
    each: &(dyn Fn(usize, TaskOut) -> Result<()> + Sync),
) -> Result<crate::stepping::events::LegCounts> {
    run_cpu_stepped(lanes, substeps, sim, None, progress, stop, each)
}

/// A lane's stepper: the configured scheme; for the window of a
/// period-`cycles` orbit from its fixed point at ψ = 0, mesh-locked, the
/// first period integrated and the rest of the window read off its legs
/// (`stepping::mesh_locked::MeshLocked::with_replay`). Sample-locked such a
/// window is integrated through (a cycle there is not stepped alike).
fn stepper(
    sim: &Simulation,
    cycles: Option<u32>,
    substeps: u32,
) -> Box<dyn stepping::Stepper<f64>> {
    match (sim.stepping, cycles) {
        (stepping::Stepping::MeshLocked, Some(c)) => Box::new(
            stepping::mesh_locked::MeshLocked::new(substeps, sim.contact_events).with_replay(c),
        ),
        _ => stepping::fixed::<f64>(sim.stepping, sim.contact_events, sim.dt, substeps),
    }
}

/// `run_cpu_each`, lane j a periodic orbit's window of `periods[j]` cycles
/// where `periods` is given (`stepper`).
#[allow(clippy::too_many_arguments)]
fn run_cpu_stepped(
    lanes: &[Lane],
    substeps: &[u32],
    sim: &Simulation,
    periods: Option<&[u32]>,
    progress: Progress,
    stop: &(dyn Fn() -> bool + Sync),
    each: &(dyn Fn(usize, TaskOut) -> Result<()> + Sync),
) -> Result<crate::stepping::events::LegCounts> {
    // the samples done, counted and reported under one lock: two lanes
    // finishing together would otherwise report out of order (a bar going
    // back)
    let done = Mutex::new(0u64);
    let counts = Mutex::new(crate::stepping::events::LegCounts::default());
    let per = sim.samples_per_point();
    let total: u64 = lanes.iter().map(|l| l.speeds.len() as u64 * per).sum();
    lanes
        .par_iter()
        .zip(substeps.par_iter())
        .enumerate()
        .try_for_each(|(j, (lane, &n))| {
            if stop() {
                return Ok(());
            }
            let p: Params<f64> = Params::new(&lane.phys, &lane.opt);
            let speeds: Vec<Speed<f64>> = lane_speeds(lane, sim, n);
            let win = Window {
                discard: sim.discard,
                average: sim.average,
            };
            let mut stepper = stepper(sim, periods.map(|p| p[j]), n);
            // a long lane (a trace's, an orbit's window) stops within its
            // samples, not only between lanes; it is then not finished
            let Some((points, end)) = run_lane_stoppable(
                &p,
                &speeds,
                win,
                &sim.diag,
                stepper.as_mut(),
                lane.init,
                None,
                stop,
            ) else {
                return Ok(());
            };
            *counts.lock().expect("no panic holds it") += stepper.counts();
            {
                let mut d = done.lock().expect("no panic holds it");
                *d += lane.speeds.len() as u64 * per;
                progress(*d, total);
            }
            // the state a diverged lane stopped at is not a state to go on from
            let diverged = points.iter().any(|x| x.m.status == STATUS_DIVERGED);
            each(
                j,
                TaskOut {
                    points,
                    end: (!diverged).then_some(end),
                },
            )
        })?;
    Ok(counts.into_inner().expect("no panic holds it"))
}
