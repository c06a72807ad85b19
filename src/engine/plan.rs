//! Planning lanes before they run: substeps per lane (the stability
//! bound, once per parameter set), the speed tables, mesh-locked cuts and
//! loop shapes, and the instance-steps a run will take.

use super::*;
use crate::config::{Config, ConfigError};

/// Chooses substeps per lane and groups lanes by them.
pub fn plan_substeps(
    lanes: &[Lane],
    sim: &Simulation,
) -> (Vec<u32>, Vec<SubstepGroup>, Vec<String>) {
    let mut per_lane = Vec::with_capacity(lanes.len());
    let mut groups: BTreeMap<u32, (usize, Bound)> = BTreeMap::new();
    let mut warned: Vec<crate::schedule::substeps::SubstepWarning> = vec![];
    // the bound depends on the instance's parameters, not its speed: one
    // evaluation per distinct parameter set (a 1024 x 1024 speed-viscosity
    // map has 1024)
    let mut cache: HashMap<crate::model::params::PhysKey, Bound> = HashMap::new();
    for lane in lanes {
        let key = lane.phys.key(&lane.opt);
        let fresh = !cache.contains_key(&key);
        let b = *cache
            .entry(key)
            .or_insert_with(|| bound(&lane.phys, &lane.opt, sim.dt));
        let (n, warn) = choose(&b, sim.substeps);
        // one per parameter set, however many speeds and starts share it
        if let Some(w) = warn
            && fresh
        {
            warned.push(w);
        }
        per_lane.push(n);
        let g = groups.entry(n).or_insert((0, b));
        g.0 += 1;
        if b.worst() > g.1.worst() {
            g.1 = b;
        }
    }
    let groups = groups
        .into_iter()
        .map(|(n, (count, b))| SubstepGroup {
            substeps: n,
            lanes: count,
            bound: (b.stiffness, b.damping),
            reason: format!(
                "{}: dt·sqrt(2k_pair/m_e) = {:.3}, dt·max(c, c_film)/m_e = {:.3} at one substep, {:.3} with {n}; RK4 limit {}",
                match sim.substeps {
                    crate::config::Substeps::Auto => format!("auto keeps dt_sub·|λ| <= {}", crate::schedule::substeps::AUTO_TARGET),
                    crate::config::Substeps::Fixed(_) => "fixed by the config".to_string(),
                },
                b.stiffness,
                b.damping,
                b.worst() / n as f64,
                crate::schedule::substeps::RK4_LIMIT
            ),
        })
        .collect();
    let warnings = crate::schedule::substeps::summarize(&warned, cache.len());
    (per_lane, groups, warnings)
}
/// The speed table of a lane for a scheme: with the mesh-locked schedule of
/// the lane's cuts where it needs one.
pub fn lane_speeds<R: Real>(lane: &Lane, sim: &Simulation, substeps: u32) -> Vec<Speed<R>> {
    let cuts = lane_cuts(lane, sim.stepping);
    lane.speeds
        .iter()
        .map(|&r| {
            let s = Speed::new(r, lane.phys.teeth_pinion, sim.dt, substeps);
            match &cuts {
                Some(c) => s.with_cuts(c, substeps),
                None => s,
            }
        })
        .collect()
}
/// The cuts of a lane when its scheme is mesh-locked.
pub fn lane_cuts(lane: &Lane, stepping: Stepping) -> Option<cuts::Cuts> {
    (stepping == Stepping::MeshLocked)
        .then(|| cuts::cuts(&Params::<f64>::new(&lane.phys, &lane.opt)))
}
/// The loop shape of a lane's dispatches: its substeps and, mesh-locked,
/// the most cuts one sample interval of its speeds can hold.
pub fn loop_shape(lane: &Lane, sim: &Simulation, substeps: u32) -> LoopShape {
    LoopShape {
        substeps,
        located: sim.contact_events == ContactEvents::Located,
        mesh_cuts: lane_cuts(lane, sim.stepping).map(|c| {
            lane.speeds
                .iter()
                .map(|&r| {
                    let sp = Speed::<f64>::new(r, lane.phys.teeth_pinion, sim.dt, substeps);
                    c.most_in_window(sp.inc_whole as u64 + 1)
                })
                .max()
                .unwrap_or(0)
        }),
    }
}
/// The shape that bounds both.
pub fn worst_shape(a: LoopShape, b: LoopShape) -> LoopShape {
    LoopShape {
        substeps: a.substeps.max(b.substeps),
        located: a.located || b.located,
        mesh_cuts: match (a.mesh_cuts, b.mesh_cuts) {
            (Some(x), Some(y)) => Some(x.max(y)),
            (x, y) => x.or(y),
        },
    }
}
/// The instance-steps lanes will take, their substeps planned on up to 64
/// of them evenly spread (the plan of a million lanes is not free).
pub fn estimate_steps(lanes: &[Lane], sim: &Simulation) -> u64 {
    if lanes.is_empty() {
        return 0;
    }
    let stride = lanes.len().div_ceil(64);
    let sample: Vec<Lane> = lanes.iter().step_by(stride).cloned().collect();
    let (subs, _, _) = plan_substeps(&sample, sim);
    let mean = subs.iter().map(|&n| n as f64).sum::<f64>() / subs.len() as f64;
    let per = sim.samples_per_point();
    let samples: u64 = lanes.iter().map(|l| l.speeds.len() as u64 * per).sum();
    (samples as f64 * mean) as u64
}

/// `[simulation] chunk_samples` against the loop cap of the substeps each
/// lane will run with: a config error before anything runs, not a failure
/// once the GPU is open. The commands call it on their lanes unless
/// `Knobs::unsafe_chunk` lets such a chunk through on purpose.
pub fn validate_chunk(cfg: &Config, lanes: &[Lane]) -> Result<(), ConfigError> {
    let Some(chunk) = cfg.sim.chunk_samples else {
        return Ok(());
    };
    let spp = cfg.sim.samples_per_point() as u32;
    let chunk = chunk.min(spp.max(1));
    let mut seen = std::collections::HashSet::new();
    for lane in lanes {
        let (n, _) = crate::schedule::substeps::choose(
            &crate::schedule::substeps::bound(&lane.phys, &lane.opt, cfg.sim.dt),
            cfg.sim.substeps,
        );
        let shape = loop_shape(lane, &cfg.sim, n);
        if !seen.insert(shape) {
            continue;
        }
        let cap = crate::gpu::shader::max_chunk(shape, spp);
        if chunk > cap {
            return Err(ConfigError {
                file: cfg.file.display().to_string(),
                key: "[simulation] chunk_samples".into(),
                message: format!(
                    "{chunk} is not allowed: at most {cap} samples per dispatch stay under the software driver's loop cap with {n} substeps ({} stepping; leave the key out for the largest)",
                    cfg.sim.stepping.name()
                ),
            });
        }
    }
    Ok(())
}
