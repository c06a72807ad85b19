//! A branches run on the seam: the families' starts (the settled
//! attractors at the range's two ends), the continuation of every branch
//! on the engine's map (GPU or CPU path), and the stable points' metrics
//! over the config's window. Nothing here prints or writes.

use super::checkpoint::{FamilyCheckpoint, Saved};
use super::continuation::Control;
use super::map::EngineMap;
use super::{BranchOut, Family, Outcome, Overlap, Seed, follow, overlaps};
use crate::config::{Config, ConfigError, Simulation};
use crate::engine::{Arithmetic, Kernels, integrate, integrate_orbit_windows};
use crate::gpu::Gpu;
use crate::observe::{Diagnostics, poincare};
use crate::report::checkpoint::Identity;
use crate::schedule::{Lane, branch_families, starts};
use crate::solver::Start;
use crate::stepping::{ContactEvents, Stepping};
use anyhow::Result;
use std::collections::BTreeMap;
use std::path::Path;

/// A fixed point's residual the corrector converges to (m, the rate over
/// ω_n): f64 maps (`orbit::Newton`'s).
pub const TOL: f64 = 1e-12;

/// An event is located when its bracket is below this in z: 1e-3 rpm of
/// speed (or 1e-11 m of DTE where the branch moves in x).
pub const LOC_TOL: f64 = 1e-5;

/// Points a branch takes at most.
pub const MAX_POINTS: usize = 4000;

/// What a branches run needs of its config, as a config error naming the
/// key: mesh-locked stepping (the map is taken at ψ = 0, a step boundary
/// only there) and f64 maps where the GPU runs them (in f32 the
/// multipliers near |μ| = 1 are good to ~2%, README "Periodic orbits":
/// too coarse to locate a fold or a doubling to 1e-3 rpm).
pub fn check_config(cfg: &Config, on_gpu: bool) -> Result<(), ConfigError> {
    let err = |key: &str, message: String| ConfigError {
        file: cfg.file.display().to_string(),
        key: key.into(),
        message,
    };
    if cfg.sim.stepping != Stepping::MeshLocked {
        return Err(err(
            "[simulation] stepping",
            "\"sample-locked\": branches need stepping = \"mesh-locked\" (the cycle map is taken at ψ = 0, a step boundary only when the steps are locked to the mesh cycle)".into(),
        ));
    }
    if Arithmetic::of(on_gpu, cfg.sim.precision).is_f32() {
        return Err(err(
            "[simulation] precision",
            "\"f32\": branches need precision = \"f64\" on the GPU (in f32 the multipliers near |μ| = 1 are good to ~2%, too coarse to locate a fold or a doubling to 1e-3 rpm); the CPU path is f64".into(),
        ));
    }
    if cfg.sim.contact_events != ContactEvents::Located {
        return Err(err(
            "[simulation] contact_events",
            "\"stepped\": branches need contact_events = \"located\" (stepped across, the map jumps where a stage straddles contact, and its Jacobian is not the flow's)".into(),
        ));
    }
    Ok(())
}

/// A computed run: its families, what was followed, the overlaps, the
/// warnings of its integrations, and its checkpoint (to be finished once
/// the tables are written).
pub struct Computed {
    pub families: Vec<Family>,
    pub out: Outcome,
    pub overlaps: Vec<Overlap>,
    pub warnings: Vec<String>,
    pub no_start: NoStart,
    /// the first family's index in the whole run (a shard's offset)
    pub first: usize,
    /// families read back from the checkpoint, not followed again
    pub resumed: usize,
    pub checkpoint: Option<FamilyCheckpoint>,
}

/// Where a run keeps its finished families: the checkpoint beside
/// `output`, new or (`resume`) read back; `backend` "gpu" or "cpu".
#[derive(Clone, Copy, Debug)]
pub struct Keep<'a> {
    pub output: &'a Path,
    pub resume: bool,
    pub backend: &'static str,
}

/// Families that had no periodic attractor at an end: (family, rpm).
pub type NoStart = Vec<(usize, f64)>;

/// The families' branch starts: from every family's starts (static
/// equilibrium, and with `[starts]` its count of states) at both ends of
/// the range, the config's window, each settled periodic attractor's last
/// section point and period; one seed per distinct orbit at an end.
fn end_seeds(
    cfg: &Config,
    families: &[Family],
    gpu: Option<(&Gpu, &Kernels)>,
    stop: &(dyn Fn() -> bool + Sync),
    warnings: &mut Vec<String>,
) -> Result<(Vec<Seed>, NoStart)> {
    let br = cfg.branches.as_ref().expect("checked");
    let mut lanes = vec![];
    let mut of = vec![];
    for (fi, f) in families.iter().enumerate() {
        for rpm in [br.from, br.to] {
            for init in starts::initials(&cfg.starts, &f.lane.phys) {
                lanes.push(Lane {
                    speeds: vec![rpm],
                    init,
                    ..f.lane.clone()
                });
                of.push((fi, rpm));
            }
        }
    }
    let sim = Simulation {
        diag: Diagnostics {
            poincare_points: cfg.sim.diag.poincare_points.max(64),
            ..Diagnostics::none()
        },
        ..cfg.sim.clone()
    };
    let res = integrate(&lanes, &sim, gpu, &|_, _| {}, stop)?;
    warnings.extend(res.warnings);
    let floor = poincare::period_floor(false, true);
    let mut seeds: Vec<Seed> = vec![];
    let mut no_start = vec![];
    for ((fi, rpm), t) in of.into_iter().zip(res.tasks) {
        let wn = families[fi].lane.phys.derived().omega_n;
        let pt = &t.points[0];
        let (period, _) = poincare::classify(&pt.sections, wn, floor);
        let x = pt.sections.last().copied();
        match (t.end, period, x) {
            (Some(_), p, Some(x)) if p > 0 => {
                let dup = seeds.iter().any(|s| {
                    s.family == fi
                        && s.rpm == rpm
                        && s.period == p
                        && (s.x[0] - x[0]).abs().max((s.x[1] - x[1]).abs() / wn) < 1e-7
                });
                if !dup {
                    seeds.push(Seed {
                        family: fi,
                        period: p,
                        x,
                        rpm,
                    });
                }
            }
            _ => {
                if !no_start.contains(&(fi, rpm))
                    && !seeds.iter().any(|s| s.family == fi && s.rpm == rpm)
                {
                    no_start.push((fi, rpm));
                }
            }
        }
    }
    no_start.retain(|&(fi, rpm)| !seeds.iter().any(|s| s.family == fi && s.rpm == rpm));
    Ok((seeds, no_start))
}

/// How far a branches run is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Progress {
    /// after each round: the rounds, the points, the families finished
    /// (those of the checkpoint among them)
    Round {
        rounds: u32,
        points: usize,
        families_done: usize,
    },
    /// the stable points' averaging windows (`metrics = "window"`), run
    /// after the last round: samples done of the total
    Windows { samples: u64, total: u64 },
}

/// Follows every family's branches (with `shard` (I, N) the I-th of N
/// blocks of them) on the engine (`gpu`: the GPU and its kernels, else the
/// CPU path), with `keep` each finished family in the checkpoint (and
/// those of a resumed one not followed again). `progress` after each round
/// and through the windows; `stop()` true ends it with
/// `stop::Interrupted`.
pub fn compute(
    cfg: &Config,
    shard: Option<(usize, usize)>,
    gpu: Option<(&Gpu, &Kernels)>,
    keep: Option<Keep>,
    stop: &(dyn Fn() -> bool + Sync),
    progress: &(dyn Fn(Progress) + Sync),
) -> Result<Computed> {
    let br = cfg.branches.as_ref().expect("checked").clone();
    let all = branch_families(cfg)?;
    // a shard's families: the I-th of N contiguous blocks
    let (lo, hi) = match shard {
        Some((i, n)) => ((i - 1) * all.len() / n, i * all.len() / n),
        None => (0, all.len()),
    };
    let families: Vec<Family> = all[lo..hi]
        .iter()
        .map(|lane| Family { lane: lane.clone() })
        .collect();
    let (mut checkpoint, restored) = match keep {
        Some(k) => {
            let id = Identity {
                config_hash: crate::job::config_hash(cfg, "branches"),
                lanes: families.len(),
                shard,
                backend: k.backend,
                precision: "f64",
            };
            if k.resume {
                let (c, done) = FamilyCheckpoint::resume(k.output, &id)?;
                (Some(c), done)
            } else {
                (
                    Some(FamilyCheckpoint::create(k.output, &id)?),
                    BTreeMap::new(),
                )
            }
        }
        None => (None, BTreeMap::new()),
    };
    // the families still to follow, by their index in `families`
    let todo: Vec<usize> = (0..families.len())
        .filter(|f| !restored.contains_key(f))
        .collect();
    let sub: Vec<Family> = todo.iter().map(|&f| families[f].clone()).collect();
    let mut warnings = vec![];
    let (seeds, sub_no_start) = if sub.is_empty() {
        (vec![], vec![])
    } else {
        end_seeds(cfg, &sub, gpu, stop, &mut warnings)?
    };
    let ctl = |_: &Family| Control {
        h_min: br.step_rpm[0] / 100.0,
        h_max: br.step_rpm[1] / 100.0,
        tol: TOL,
        loc_tol: LOC_TOL,
        max_newton: 8,
        max_points: MAX_POINTS,
        range: [br.from, br.to],
    };
    let mut eval = EngineMap {
        sim: cfg.sim.clone(),
        round: Box::new(move |tasks: &[Lane], sim: &Simulation| {
            Ok(integrate(tasks, sim, gpu, &|_, _| {}, stop)?.tasks)
        }),
        // the CPU path runs every task's window whole: windows within
        // 25% of each other per run; the GPU's lanes side by side, one run
        // per period
        bucket: if gpu.is_some() { 0.0 } else { 1.25 },
        tol: TOL,
    };
    let ends = |f: usize| -> Vec<f64> {
        sub_no_start
            .iter()
            .filter(|(g, _)| *g == f)
            .map(|&(_, rpm)| rpm)
            .collect()
    };
    let families_done = std::cell::Cell::new(restored.len());
    let mut finished = |f: usize, bs: &[BranchOut]| -> Result<()> {
        families_done.set(families_done.get() + 1);
        if let Some(ck) = checkpoint.as_mut() {
            let branches = bs
                .iter()
                .map(|b| BranchOut {
                    family: todo[f],
                    ..b.clone()
                })
                .collect();
            ck.append(
                todo[f],
                &Saved {
                    branches,
                    no_start: ends(f),
                },
            )?;
        }
        Ok(())
    };
    let followed = follow(
        &sub,
        &seeds,
        &ctl,
        br.max_period,
        &mut eval,
        stop,
        &|rounds, points| {
            progress(Progress::Round {
                rounds,
                points,
                families_done: families_done.get(),
            })
        },
        &mut finished,
    )?;
    // the restored and the followed families, in family order
    let mut out = Outcome {
        branches: vec![],
        rounds: followed.rounds,
        asks: followed.asks,
    };
    let mut no_start = vec![];
    let mut followed_by: Vec<Vec<BranchOut>> = vec![vec![]; sub.len()];
    for b in followed.branches {
        let f = b.family;
        followed_by[f].push(BranchOut {
            family: todo[f],
            ..b
        });
    }
    for f in 0..families.len() {
        match restored.get(&f) {
            Some(s) => {
                out.branches.extend(s.branches.iter().cloned());
                no_start.extend(s.no_start.iter().map(|&rpm| (f, rpm)));
            }
            None => {
                let k = todo.iter().position(|&t| t == f).expect("to follow");
                out.branches.append(&mut followed_by[k]);
                no_start.extend(ends(k).into_iter().map(|rpm| (f, rpm)));
            }
        }
    }
    if br.window_metrics {
        stable_metrics(cfg, &families, &mut out, gpu, stop, progress)?;
    }
    let ov = overlaps(&out, families.len());
    Ok(Computed {
        families,
        out,
        overlaps: ov,
        warnings,
        no_start,
        first: lo,
        resumed: restored.len(),
        checkpoint,
    })
}

/// The task of a point's window: its family's lane at its speed, from its
/// fixed point at ψ = 0.
pub fn window_task(family: &Family, p: &super::continuation::Point) -> Lane {
    Lane {
        speeds: vec![p.rpm],
        init: Start {
            e: p.x[0],
            v: p.x[1],
            ..Start::default()
        },
        ..family.lane.clone()
    }
}

/// The stable points' metrics over the config's averaging window from
/// their fixed points (MODEL.md §12: a settled grid row's); the unstable
/// keep their orbit's own (`shape`: four periods; a window would leave an
/// unstable orbit within a few cycles).
fn stable_metrics(
    cfg: &Config,
    families: &[Family],
    out: &mut Outcome,
    gpu: Option<(&Gpu, &Kernels)>,
    stop: &(dyn Fn() -> bool + Sync),
    progress: &(dyn Fn(Progress) + Sync),
) -> Result<()> {
    let mut tasks = vec![];
    let mut periods = vec![];
    let mut at = vec![];
    for (bi, b) in out.branches.iter().enumerate() {
        for (pi, p) in b.points.iter().enumerate() {
            if p.stable() {
                tasks.push(window_task(&families[b.family], p));
                periods.push(b.period);
                at.push((bi, pi));
            }
        }
    }
    if tasks.is_empty() {
        return Ok(());
    }
    let sim = Simulation {
        discard: 0,
        diag: Diagnostics::none(),
        ..cfg.sim.clone()
    };
    let res = integrate_orbit_windows(
        &tasks,
        &periods,
        &sim,
        gpu,
        &|samples, total| progress(Progress::Windows { samples, total }),
        stop,
    )?;
    for ((bi, pi), t) in at.into_iter().zip(res.tasks) {
        if t.end.is_some() {
            out.branches[bi].points[pi].metrics = t.points[0].m;
        }
    }
    Ok(())
}
