//! `gearlube-gpu trace`: every sample of one operating point, per model.
//!
//! How a trace is made (CPU, f64 RK4 with the stepping and the substeps
//! `grid --backend cpu` would choose for the same instance, so a trace is
//! the grid's or the sweep's own trajectory, not a look-alike; mesh-locked,
//! the recorded samples are the Hermite states at t = n dt, the forces
//! evaluated there in the segment's regime):
//!
//! - **Models**: the `model` axis of `[grid]` (or, failing that, of
//!   `[sweep]`; with `--branch` the sweep's axis is preferred), else the
//!   config's top-level `model`. One trace per model, all in one CSV with a
//!   `model` column. Other axes (viscosity, …) are not expanded: the base
//!   values of `[gear]`/`[lubricant]` apply.
//! - **Without `--branch`**: from static equilibrium (ψ = 0) at `--speed`,
//!   `discard` samples are thrown away, then `N = ceil(cycles · 60 /
//!   (z_p · rpm · dt))` samples (exactly `cycles` mesh cycles, rounded up to
//!   a whole sample) are recorded. This is a grid instance: when
//!   `N >= average`, the first `average` recorded samples are the grid's
//!   averaging window, so their RMS is its RDTE.
//! - **With `--branch up`**: the `[sweep]` speeds below `--speed` in
//!   ascending order, each with `discard + average` samples and the state
//!   carried on (as a sweep lane does), then `--speed` itself with `discard`
//!   and the recorded samples. `--branch down` walks the sweep speeds above
//!   `--speed`, descending. A sweep speed equal to `--speed` (to 1e-9
//!   relative) is not walked twice: `--speed` is recorded in its place.
//!
//! Columns (SI): `model, t, psi, dte, dte_rate, film, contact, pairs, f_en,
//! f_hn_squeeze, f_hn_entrain, f_friction, t_mp`. `t` is the time since the
//! end of the discard at `--speed` (the first recorded sample is at `t = dt`);
//! `psi` the mesh phase in [0, 1) after the sample; `film` is the signed
//! drive-flank gap `x = b − DTE` of MODEL.md §5: positive while the flanks are
//! apart, negative while the drive flank touches (then `−film` is the tooth
//! deflection δ), no saturation at h_min applied; `contact` is `drive`,
//! `separated` or `back`; the force columns are `physics::forces` at the
//! recorded state.

use crate::config::{self, AxisKey, AxisValues, Config, ConfigError, validate_instance};
use crate::model::physics::{CONTACT_APART, CONTACT_BACK, CONTACT_DRIVE};
use crate::model::{Model, Params, Speed};
use crate::observe::moments::{Metrics, STATUS_DIVERGED};
use crate::report;
pub use crate::report::trace_rows::{Branch, Plan, Trace, TraceRow};
use crate::schedule::substeps::{bound, choose};
use crate::session::Failure;
use crate::solver::{Start, Window};
use anyhow::anyhow;
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

pub const COLUMNS: [&str; 13] = [
    "model",
    "t",
    "psi",
    "dte",
    "dte_rate",
    "film",
    "contact",
    "pairs",
    "f_en",
    "f_hn_squeeze",
    "f_hn_entrain",
    "f_friction",
    "t_mp",
];

pub fn contact_name(c: u32) -> &'static str {
    match c {
        CONTACT_DRIVE => "drive",
        CONTACT_APART => "separated",
        CONTACT_BACK => "back",
        _ => "?",
    }
}

fn cfg_err(cfg: &Config, key: &str, message: String) -> ConfigError {
    ConfigError {
        file: cfg.file.display().to_string(),
        key: key.into(),
        message,
    }
}

fn model_axis(axes: Option<&[config::Axis]>) -> Option<Vec<Model>> {
    axes?.iter().find_map(|a| match (&a.key, &a.values) {
        (AxisKey::Model, AxisValues::Models(m)) => Some(m.clone()),
        _ => None,
    })
}

/// The models to trace: `[grid]`'s model axis, else `[sweep]`'s (the other
/// way round with a branch), else the config's `model`.
pub fn models(cfg: &Config, branch: Option<Branch>) -> Vec<Model> {
    let grid = model_axis(cfg.grid.as_deref());
    let sweep = model_axis(cfg.sweep.as_ref().map(|s| s.axes.as_slice()));
    let found = if branch.is_some() {
        sweep.or(grid)
    } else {
        grid.or(sweep)
    };
    let mut ms = found.unwrap_or_else(|| vec![cfg.opt.model]);
    let mut seen = vec![];
    ms.retain(|m| {
        let new = !seen.contains(m);
        seen.push(*m);
        new
    });
    ms
}

/// Samples in `cycles` mesh cycles at `rpm`, rounded up to a whole sample
/// (the 1e-9 keeps an exact whole number, 40 at 3000 rpm, from rounding up
/// on its last bit).
pub fn samples_for(cycles: u32, rpm: f64, teeth_pinion: f64, dt: f64) -> u64 {
    let per_cycle = 60.0 / (teeth_pinion * rpm * dt);
    (cycles as f64 * per_cycle - 1e-9).ceil().max(1.0) as u64
}

/// Speeds walked before `speed` on a branch: the sweep's speeds below it
/// ascending (up) or above it descending (down).
pub fn approach(cfg: &Config, speed: f64, branch: Branch) -> Result<Vec<f64>, ConfigError> {
    let sw = cfg.sweep.as_ref().ok_or_else(|| {
        cfg_err(
            cfg,
            "[sweep]",
            format!(
                "missing: --branch {} walks the [sweep] speeds to --speed; add a [sweep] table with speed_rpm = {{ from, to, ratio }}",
                branch.name()
            ),
        )
    })?;
    let same = |s: f64| (s - speed).abs() <= 1e-9 * speed;
    let mut path: Vec<f64> = match branch {
        Branch::Up => sw
            .speeds
            .iter()
            .copied()
            .filter(|&s| s < speed && !same(s))
            .collect(),
        Branch::Down => sw
            .speeds
            .iter()
            .copied()
            .filter(|&s| s > speed && !same(s))
            .collect(),
    };
    path.sort_by(f64::total_cmp);
    if branch == Branch::Down {
        path.reverse();
    }
    Ok(path)
}

/// Resolves and validates what to trace (config errors: exit status 2).
pub fn plan(
    cfg: &Config,
    speed: f64,
    branch: Option<Branch>,
    cycles: u32,
) -> Result<Plan, ConfigError> {
    if !(speed.is_finite() && speed > 0.0) {
        return Err(cfg_err(
            cfg,
            "--speed",
            format!("{speed} is not allowed: a pinion speed in rpm, finite and > 0"),
        ));
    }
    if cycles == 0 {
        return Err(cfg_err(
            cfg,
            "--cycles",
            "0 is not allowed: record at least one mesh cycle".into(),
        ));
    }
    validate_instance(cfg, &cfg.phys, Some(speed))?;
    let path = match branch {
        None => vec![],
        Some(b) => approach(cfg, speed, b)?,
    };
    for &s in &path {
        validate_instance(cfg, &cfg.phys, Some(s))?;
    }
    let samples = samples_for(cycles, speed, cfg.phys.teeth_pinion, cfg.sim.dt);
    if samples > 50_000_000 {
        return Err(cfg_err(
            cfg,
            "--cycles",
            format!(
                "{cycles} is not allowed: {samples} samples per model, more than the 50 million a trace holds in memory"
            ),
        ));
    }
    Ok(Plan {
        models: models(cfg, branch),
        speed,
        branch,
        path,
        samples: samples as u32,
    })
}

fn diverged(m: Model, rpm: f64, at: &Metrics<f64>, what: &str) -> anyhow::Error {
    anyhow!(
        "{} diverged at {rpm} rpm ({what}), sample {} of that operating point: |DTE| left its physical bound or went non-finite",
        m.name(),
        at.diverged_sample
    )
}

/// `run_lane` at one speed that asks `stop` as it goes (a trace's window
/// is one lane, as long as `--cycles` makes it): `Interrupted` when it says
/// stop.
fn lane_at(
    p: &Params<f64>,
    speed: Speed<f64>,
    win: Window,
    stepper: &mut dyn crate::solver::Stepper<f64>,
    start: Start<f64>,
    mut observe: impl FnMut(&crate::solver::lane::Sample<f64>),
    stop: &(dyn Fn() -> bool + Sync),
) -> anyhow::Result<(Vec<Metrics<f64>>, Start<f64>)> {
    let (points, end) = crate::solver::run_lane_stoppable(
        p,
        &[speed],
        win,
        &crate::observe::Diagnostics::none(),
        stepper,
        start,
        Some(&mut observe),
        stop,
    )
    .ok_or(crate::stop::Interrupted)?;
    Ok((points.into_iter().map(|x| x.m).collect(), end))
}

/// Integrates the plan, models in parallel. `progress(done, total)` in
/// samples; `stop()` true ends it within a few thousand samples
/// (`stop::Interrupted`).
pub fn compute(
    cfg: &Config,
    plan: &Plan,
    progress: &(dyn Fn(u64, u64) + Sync),
    stop: &(dyn Fn() -> bool + Sync),
) -> anyhow::Result<Vec<Trace>> {
    let sim = &cfg.sim;
    let per = sim.samples_per_point();
    let total = plan.models.len() as u64
        * (plan.path.len() as u64 * per + sim.discard as u64 + plan.samples as u64);
    let done = AtomicU64::new(0);
    plan.models
        .par_iter()
        .map(|&model| {
            let mut opt = cfg.opt;
            opt.model = model;
            let p: Params<f64> = Params::new(&cfg.phys, &opt);
            let (n, _) = choose(&bound(&cfg.phys, &opt, sim.dt), sim.substeps);
            let mut stepper =
                crate::stepping::fixed::<f64>(sim.stepping, sim.contact_events, sim.dt, n);
            let cuts = (sim.stepping == crate::stepping::Stepping::MeshLocked)
                .then(|| crate::stepping::cuts::cuts(&p));
            let speed = |r: f64| {
                let s = Speed::new(r, cfg.phys.teeth_pinion, sim.dt, n);
                match &cuts {
                    Some(c) => s.with_cuts(c, n),
                    None => s,
                }
            };
            let mut start = Start::<f64>::default();
            // one call per speed: the lane driver carries nothing but the
            // state between speeds, so this is the sweep lane's trajectory
            for &r in &plan.path {
                let win = Window {
                    discard: sim.discard,
                    average: sim.average,
                };
                let (ms, s) = lane_at(&p, speed(r), win, stepper.as_mut(), start, |_| {}, stop)?;
                if ms[0].status == STATUS_DIVERGED {
                    return Err(diverged(model, r, &ms[0], "on the way to the traced speed"));
                }
                start = s;
                let d = done.fetch_add(per, Ordering::Relaxed) + per;
                progress(d, total);
            }
            let dte_static = p.b + p.delta_s;
            let mut rows = Vec::with_capacity(plan.samples as usize);
            let win = Window {
                discard: sim.discard,
                average: plan.samples,
            };
            let (ms, _) = lane_at(
                &p,
                speed(plan.speed),
                win,
                stepper.as_mut(),
                start,
                |s| {
                    let dte = dte_static + s.e;
                    rows.push(TraceRow {
                        t: s.index as f64 * sim.dt,
                        psi_u: s.psi,
                        e: s.e,
                        dte,
                        dte_rate: s.v,
                        film: p.b - dte,
                        forces: *s.forces,
                    });
                },
                stop,
            )?;
            if ms[0].status == STATUS_DIVERGED {
                return Err(diverged(model, plan.speed, &ms[0], "the traced speed"));
            }
            let d = done.fetch_add(sim.discard as u64 + plan.samples as u64, Ordering::Relaxed)
                + sim.discard as u64
                + plan.samples as u64;
            progress(d, total);
            Ok(Trace {
                model,
                substeps: n,
                path: plan.path.clone(),
                window: ms[0],
                rows,
                legs: stepper.counts(),
            })
        })
        .collect()
}

/// The trace as a table: every number as `{:e}` writes it (the shortest
/// form that reads back to the same f64), `NaN` where not finite; the CLI's
/// CSV is written from it.
pub fn table(traces: &[Trace]) -> report::frame::Frame {
    use report::columns::Cell;
    use report::frame::{ColumnKind, Frame};
    let kinds: Vec<(&str, ColumnKind)> = COLUMNS
        .iter()
        .map(|&n| {
            let k = match n {
                "model" | "contact" => ColumnKind::Text,
                "pairs" => ColumnKind::Int,
                _ => ColumnKind::Exp,
            };
            (n, k)
        })
        .collect();
    let mut t = Frame::typed(&kinds);
    let num = |x: f64| Cell::Real(if x.is_finite() { x } else { f64::NAN });
    for tr in traces {
        for r in &tr.rows {
            let f = &r.forces;
            t.push_row(vec![
                Cell::Text(tr.model.name()),
                num(r.t),
                num(r.psi()),
                num(r.dte),
                num(r.dte_rate),
                num(r.film),
                Cell::Text(contact_name(f.contact)),
                Cell::Int(f.pairs as u64),
                num(f.f_en),
                num(f.f_hn_squeeze),
                num(f.f_hn_entrain),
                num(f.f_friction),
                num(f.t_mp),
            ]);
        }
    }
    t
}

/// Output files besides the CSV: manifest, then the plots if asked for.
pub fn outputs(output: &Path, plot: bool) -> Vec<PathBuf> {
    let mut v = vec![report::sibling(output, ".manifest.json")];
    if plot {
        v.extend(report::trace_plots::paths(output));
    }
    v
}

/// The trace's manifest (`output`: what the CSV is written to).
pub fn manifest(
    cfg: &Config,
    plan: &Plan,
    cycles: u32,
    output: &Path,
    traces: &[Trace],
    wall_s: f64,
) -> report::manifest::Manifest {
    let sim = &cfg.sim;
    let steps: u64 = traces
        .iter()
        .map(|t| {
            (t.path.len() as u64 * sim.samples_per_point()
                + sim.discard as u64
                + plan.samples as u64)
                * t.substeps as u64
        })
        .sum();
    let samples: u64 = traces
        .iter()
        .map(|t| {
            t.path.len() as u64 * sim.samples_per_point() + sim.discard as u64 + plan.samples as u64
        })
        .sum();
    let mut groups: Vec<crate::engine::SubstepGroup> = vec![];
    for t in traces {
        let mut opt = cfg.opt;
        opt.model = t.model;
        let b = bound(&cfg.phys, &opt, sim.dt);
        groups.push(crate::engine::SubstepGroup {
            substeps: t.substeps,
            lanes: 1,
            bound: (b.stiffness, b.damping),
            reason: format!(
                "{}: dt·|λ| = {:.3} at one substep",
                t.model.name(),
                b.worst()
            ),
        });
    }
    let warned: Vec<_> = traces
        .iter()
        .filter_map(|t| {
            let mut opt = cfg.opt;
            opt.model = t.model;
            choose(&bound(&cfg.phys, &opt, sim.dt), sim.substeps).1
        })
        .collect();
    let warnings = crate::schedule::substeps::summarize(&warned, traces.len());
    let info = crate::engine::RunInfo {
        backend: "cpu".into(),
        adapter: None,
        precision: crate::engine::Arithmetic::Cpu,
        substeps: groups,
        warnings,
        wall_s,
        compile_s: 0.0,
        backend_choice: None,
        instance_steps: steps,
        instance_steps_per_s: steps as f64 / wall_s.max(1e-9),
        samples_per_s: samples as f64 / wall_s.max(1e-9),
        chunk_samples: vec![],
        legs: traces.iter().fold(Default::default(), |mut a, t| {
            a += t.legs;
            a
        }),
        located: cfg.sim.contact_events == crate::stepping::ContactEvents::Located,
    };
    let rows: usize = traces.iter().map(|t| t.rows.len()).sum();
    let mut man = report::manifest::build(
        cfg,
        "trace",
        &output.display().to_string(),
        traces.len(),
        rows,
        &info,
    );
    let per_model: Vec<serde_json::Value> = traces
        .iter()
        .map(|t| {
            serde_json::json!({
                "model": t.model.name(),
                "substeps": t.substeps,
                "recorded_window": {
                    "rdte": t.window.rdte,
                    "odte": t.window.odte,
                    "dte_min": t.window.dte_min,
                    "dte_max": t.window.dte_max,
                    "separated_fraction": t.window.separated_fraction,
                    "back_contact_fraction": t.window.back_contact_fraction,
                },
            })
        })
        .collect();
    man.rest.insert(
        "trace".into(),
        serde_json::json!({
            "speed_rpm": plan.speed,
            "branch": plan.branch.map(|b| b.name()),
            "path_speeds_rpm": plan.path,
            "cycles": cycles,
            "samples_recorded": plan.samples,
            "discard": sim.discard,
            "average_per_path_speed": sim.average,
            "start": "static equilibrium, psi = 0",
            "t": "time since the end of the discard at speed_rpm; first sample at t = dt",
            "film": "signed drive-flank gap b - DTE (negative while the drive flank touches)",
            "models": per_model,
        }),
    );
    man
}

pub fn run(
    config: &Path,
    speed: f64,
    branch: Option<Branch>,
    cycles: u32,
    output: &Path,
    plot: bool,
    force: bool,
) -> Result<(), Failure> {
    let cfg = config::load(config)?;
    let plan = plan(&cfg, speed, branch, cycles)?;
    report::check_writable(output, force)?;
    for f in outputs(output, plot) {
        report::check_writable(&f, force)?;
    }
    let sim = &cfg.sim;
    let total = plan.models.len() as u64
        * (plan.path.len() as u64 * sim.samples_per_point()
            + sim.discard as u64
            + plan.samples as u64);
    let pb = crate::session::progress_bar(total, "trace");
    let progress = |d: u64, _t: u64| pb.set_position(d);
    let stop = crate::session::stop_flag();
    let t0 = Instant::now();
    let traces = compute(&cfg, &plan, &progress, &|| stop.load(Ordering::SeqCst));
    pb.finish_and_clear();
    let traces = traces?;
    let wall_s = t0.elapsed().as_secs_f64();
    report::write_atomic(output, table(&traces).csv().as_bytes())?;
    let man = manifest(&cfg, &plan, cycles, output, &traces, wall_s);
    report::write_manifest(output, &man)?;
    if plot {
        let b = cfg.phys.derived().b;
        for f in report::trace_plots::trace_plots(output, &traces, b, cfg.phys.torque, &plan)? {
            eprintln!("plot: {}", f.display());
        }
    }
    for t in &traces {
        eprintln!(
            "{}: {} substeps, RMS DTE {:.4} um over {} recorded samples, DTE {:.2}..{:.2} um, separated {:.1}%, back contact {:.1}%",
            t.model.name(),
            t.substeps,
            t.window.rdte * 1e6,
            t.rows.len(),
            t.window.dte_min * 1e6,
            t.window.dte_max * 1e6,
            100.0 * t.window.separated_fraction,
            100.0 * t.window.back_contact_fraction,
        );
    }
    eprintln!(
        "{} model(s) at {} rpm{}{} in {:.2} s -> {}",
        traces.len(),
        plan.speed,
        match plan.branch {
            Some(b) => format!(", {} branch", b.name()),
            None => String::new(),
        },
        if plan.path.is_empty() {
            String::new()
        } else {
            format!(" (via {} sweep speeds)", plan.path.len())
        },
        wall_s,
        output.display()
    );
    Ok(())
}
