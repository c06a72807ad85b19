//! `gearlube-gpu branches CONFIG [-o branches.csv] [--plot] [--compare
//! SWEEP.csv] [--shard I/N]`: every family's periodic branches followed in
//! speed over `[branches]` (`branches::run`), written as three tables and a
//! manifest, with `--plot` the figures. The CLI's side: files, the stop,
//! progress and the closing line.

use crate::branches::run::{Computed, Keep, check_config, compute};
use crate::branches::{plots, tables};
use crate::config::{self, AxisKey, AxisValues};
use crate::engine::{Backend, Kernels};
use crate::report;
use crate::session::Failure;
use anyhow::{Context, anyhow};
use std::path::{Path, PathBuf};

/// What the command was asked.
pub struct Request<'a> {
    pub config: &'a Path,
    pub output: &'a Path,
    pub backend: Backend,
    pub adapter: Option<&'a str>,
    pub knobs: &'a crate::knobs::Knobs,
    pub plot: bool,
    pub force: bool,
    pub compare: Option<&'a Path>,
    /// (I, N): this run's share of the families, I in 1..=N
    pub shard: Option<(usize, usize)>,
    /// go on from the checkpoint beside `output`
    pub resume: bool,
}

/// The files a run writes beside its output.
pub struct Outputs {
    pub points: PathBuf,
    pub events: PathBuf,
    pub overlap: PathBuf,
    pub manifest: PathBuf,
    pub plots: Vec<PathBuf>,
}

pub fn outputs(output: &Path, plot: bool) -> Outputs {
    Outputs {
        points: output.to_path_buf(),
        events: report::sibling(output, "_events.csv"),
        overlap: report::sibling(output, "_overlap.csv"),
        manifest: report::sibling(output, ".manifest.json"),
        plots: if plot {
            ["_odte.png", "_multipliers.png", "_set.png"]
                .iter()
                .map(|s| report::sibling(output, s))
                .collect()
        } else {
            vec![]
        },
    }
}

/// The numeric axis the bifurcation set is drawn over: the first of the
/// `[branches]` axes other than the model with more than one value.
fn set_axis(cfg: &config::Config) -> Option<(&'static str, usize)> {
    let br = cfg.branches.as_ref()?;
    br.axes
        .iter()
        .enumerate()
        .find_map(|(i, a)| match (&a.key, &a.values) {
            (AxisKey::Param(k), AxisValues::Numbers(v)) if v.len() > 1 => Some((*k, i)),
            _ => None,
        })
}

/// A sweep's rows for `--compare`: (family, rpm, ODTE, periodic) of the
/// rows whose model, viscosity and film width are a family's.
fn compare_rows(path: &Path, c: &Computed) -> anyhow::Result<Vec<(usize, f64, f64, bool)>> {
    let mut rd =
        csv::Reader::from_path(path).with_context(|| format!("cannot read {}", path.display()))?;
    let h = rd.headers()?.clone();
    let col = |n: &str| {
        h.iter()
            .position(|x| x == n)
            .ok_or_else(|| anyhow!("{}: no column {n} (a sweep's CSV has it)", path.display()))
    };
    let (cm, cs, cv, cf, co, cp) = (
        col("model")?,
        col("speed_rpm")?,
        col("viscosity")?,
        col("film_width")?,
        col("odte")?,
        col("period")?,
    );
    let mut out = vec![];
    for r in rd.records() {
        let r = r?;
        let num = |i: usize| r[i].parse::<f64>().unwrap_or(f64::NAN);
        let fam = c.families.iter().position(|f| {
            f.lane.opt.model.name() == &r[cm]
                && (f.lane.phys.viscosity - num(cv)).abs() <= 1e-12 * f.lane.phys.viscosity
                && (f.lane.phys.film_width - num(cf)).abs() <= 1e-12 * f.lane.phys.film_width
        });
        if let Some(fi) = fam {
            out.push((fi, num(cs), num(co), r[cp].parse::<u32>().unwrap_or(0) > 0));
        }
    }
    Ok(out)
}

/// How many periodic sweep rows lie within 1% in ODTE of a stable branch
/// point of their family at their speed (interpolated along the branch).
fn compare_summary(rows: &[(usize, f64, f64, bool)], c: &Computed) -> (usize, usize, f64) {
    let mut n = 0;
    let mut within = 0;
    let mut worst = 0.0f64;
    for &(fi, rpm, odte, periodic) in rows {
        if !periodic || !odte.is_finite() {
            continue;
        }
        let mut best = f64::INFINITY;
        for b in c.out.branches.iter().filter(|b| b.family == fi) {
            for w in b.points.windows(2) {
                let (a, z) = (&w[0], &w[1]);
                if !(a.stable() && z.stable()) {
                    continue;
                }
                let (lo, hi) = (a.rpm.min(z.rpm), a.rpm.max(z.rpm));
                if rpm < lo || rpm > hi || hi == lo {
                    continue;
                }
                let t = (rpm - a.rpm) / (z.rpm - a.rpm);
                let o = a.metrics.odte + t * (z.metrics.odte - a.metrics.odte);
                best = best.min((o - odte).abs() / odte.abs());
            }
        }
        if best.is_finite() {
            n += 1;
            worst = worst.max(best);
            if best <= 0.01 {
                within += 1;
            }
        }
    }
    (n, within, worst)
}

/// A run computed: what was followed, on what, in how long.
pub struct Done {
    pub c: Computed,
    pub backend: String,
    pub wall_s: f64,
}

/// Opens the backend, checks the config against it and follows every
/// family's branches (`shard`: the I-th of N blocks of them; `keep`: the
/// output whose checkpoint keeps the finished families, and whether to
/// resume it): the CLI's and the Python module's run, nothing printed and
/// nothing written but the checkpoint.
#[allow(clippy::too_many_arguments)]
pub fn follow_all(
    cfg: &config::Config,
    shard: Option<(usize, usize)>,
    keep: Option<(&Path, bool)>,
    backend: Backend,
    adapter: Option<&str>,
    knobs: &crate::knobs::Knobs,
    stop: &(dyn Fn() -> bool + Sync),
    progress: &(dyn Fn(crate::branches::run::Progress) + Sync),
    warn: &dyn Fn(&str),
) -> Result<Done, Failure> {
    let fams = crate::schedule::branch_families(cfg)?;
    if let Some((i, n)) = shard
        && !(1 <= i && i <= n && n <= fams.len())
    {
        return Err(Failure::Config(config::ConfigError {
            file: cfg.file.display().to_string(),
            key: "--shard".into(),
            message: format!(
                "{i}/{n}: I in 1..=N, and N at most the {} families",
                fams.len()
            ),
        }));
    }
    let gpu = crate::session::open_backend_warned(cfg, backend, adapter, knobs, warn)?;
    check_config(cfg, gpu.is_some())?;
    let kernels = match &gpu {
        Some(g) => Some(Kernels::new(g, cfg.sim.precision).map_err(Failure::Run)?),
        None => None,
    };
    let g = gpu.as_ref().zip(kernels.as_ref());
    let backend = match &gpu {
        Some(g) => format!("{} (f64)", g.desc.name),
        None => "CPU (f64 RK4)".into(),
    };
    let t0 = std::time::Instant::now();
    let keep = keep.map(|(output, resume)| Keep {
        output,
        resume,
        backend: if g.is_some() { "gpu" } else { "cpu" },
    });
    let c = compute(cfg, shard, g, keep, stop, progress).map_err(Failure::from)?;
    for w in &c.warnings {
        warn(w);
    }
    for &(f, rpm) in &c.no_start {
        warn(&format!(
            "family {} ({}) has no settled periodic attractor at {rpm} rpm from its starts: no branch starts there",
            c.first + f,
            plots::family_label(&c.families[f])
        ));
    }
    Ok(Done {
        c,
        backend,
        wall_s: t0.elapsed().as_secs_f64(),
    })
}

/// The run's manifest.
pub fn manifest(
    config_file: &str,
    shard: Option<(usize, usize)>,
    cfg: &config::Config,
    c: &Computed,
    backend: &str,
    wall: f64,
) -> serde_json::Value {
    let br = cfg.branches.as_ref().expect("checked");
    let events: usize = c.out.branches.iter().map(|b| b.events.len()).sum();
    let points: usize = c.out.branches.iter().map(|b| b.points.len()).sum();
    serde_json::json!({
        "tool": "gearlube-gpu",
        "version": env!("CARGO_PKG_VERSION"),
        "command": "branches",
        "argv": std::env::args().collect::<Vec<_>>(),
        "config_file": config_file,
        "config_as_written": cfg.raw.clone(),
        "backend": backend,
        "range_rpm": [br.from, br.to],
        "max_period": br.max_period,
        "step_rpm": br.step_rpm,
        "config_hash": format!("{:016x}", crate::job::config_hash(cfg, "branches")),
        "families": c.families.len(),
        "families_total": crate::schedule::branch_families(cfg).map(|f| f.len()).unwrap_or(c.families.len()),
        "resumed_families": c.resumed,
        "shard": shard.map(|(i, n)| serde_json::json!({
            "index": i,
            "count": n,
            "first_lane": c.first,
            "lanes": c.families.len(),
            "total_lanes": crate::schedule::branch_families(cfg).map(|f| f.len()).unwrap_or(0),
        })),
        "branches": c.out.branches.len(),
        "points": points,
        "events": events,
        "overlap_intervals": c.overlaps.len(),
        "rounds": c.out.rounds,
        "map_evaluations": c.out.asks,
        "tolerances": {
            "residual_m": crate::branches::run::TOL,
            "event_bracket_z": crate::branches::run::LOC_TOL,
            "event_bracket_rpm": crate::branches::run::LOC_TOL * 100.0,
            "offset_m": crate::branches::map::OFFSET,
            "speed_offset_rpm": crate::branches::map::SPEED_OFFSET,
        },
        "no_periodic_start": c.no_start.iter().map(|&(f, rpm)| serde_json::json!({"family": c.first + f, "speed_rpm": rpm})).collect::<Vec<_>>(),
        "warnings": c.warnings,
        "wall_time_s": wall,
    })
}

pub fn run(r: &Request) -> Result<(), Failure> {
    let cfg = config::load(r.config)?;
    let out = outputs(r.output, r.plot);
    // as `grid`: an interrupted run's checkpoint is continued (--resume)
    // or replaced (--force), never overwritten by accident
    let ck_path = report::checkpoint::path_for(r.output);
    if !r.resume {
        if ck_path.exists() && !r.force {
            return Err(Failure::Input(format!(
                "{} holds an interrupted run; pass --resume to continue it or --force to start over",
                ck_path.display()
            )));
        }
        for p in [&out.points, &out.events, &out.overlap]
            .into_iter()
            .chain(out.plots.iter())
        {
            report::check_writable(p, r.force)?;
        }
    }
    let stop = crate::session::stop_flag();
    let t0 = std::time::Instant::now();
    let last = std::sync::Mutex::new(std::time::Instant::now());
    let total = crate::schedule::branch_families(&cfg)?.len();
    let families = r
        .shard
        .map_or(total, |(i, n)| i * total / n - (i - 1) * total / n);
    let progress = |p: crate::branches::run::Progress| {
        let mut l = last.lock().expect("no panic holds it");
        if l.elapsed().as_secs_f64() >= 10.0 {
            let t = t0.elapsed().as_secs_f64();
            match p {
                crate::branches::run::Progress::Round {
                    rounds,
                    points,
                    families_done,
                } => eprintln!(
                    "branches: round {rounds}, {points} points, {families_done} of {families} families finished, {t:.0} s"
                ),
                crate::branches::run::Progress::Windows { samples, total } => eprintln!(
                    "branches: the stable points' windows, {:.0}% of {total} samples, {t:.0} s",
                    100.0 * samples as f64 / total.max(1) as f64
                ),
            }
            *l = std::time::Instant::now();
        }
    };
    let Done {
        mut c,
        backend,
        wall_s: wall,
    } = follow_all(
        &cfg,
        r.shard,
        Some((r.output, r.resume)),
        r.backend,
        r.adapter,
        r.knobs,
        &|| stop.load(std::sync::atomic::Ordering::SeqCst),
        &progress,
        &|w| eprintln!("warning: {w}"),
    )?;
    let extra = crate::schedule::extra_columns(&cfg.branches.as_ref().expect("checked").axes);
    let (pts, evs, ovl) = tables::render(&c.out, &c.overlaps, &c.families, &extra);
    report::write_atomic(&out.points, pts.csv().as_bytes()).map_err(Failure::Run)?;
    report::write_atomic(&out.events, evs.csv().as_bytes()).map_err(Failure::Run)?;
    report::write_atomic(&out.overlap, ovl.csv().as_bytes()).map_err(Failure::Run)?;
    let man = manifest(
        &r.config.display().to_string(),
        r.shard,
        &cfg,
        &c,
        &backend,
        wall,
    );
    report::write_atomic(
        &out.manifest,
        serde_json::to_string_pretty(&man)
            .map_err(|e| Failure::Run(e.into()))?
            .as_bytes(),
    )
    .map_err(Failure::Run)?;
    if let Some(ck) = c.checkpoint.take() {
        ck.finish();
    }
    let compare = match r.compare {
        Some(p) => {
            let rows = compare_rows(p, &c).map_err(Failure::Run)?;
            let (n, within, worst) = compare_summary(&rows, &c);
            eprintln!(
                "compare: {within} of the {n} periodic sweep rows on a stable branch within 1% in ODTE (the worst {:.2}%)",
                100.0 * worst
            );
            rows
        }
        None => vec![],
    };
    if r.plot {
        plots::odte(&out.plots[0], &c.out, &c.families, &compare).map_err(Failure::Run)?;
        plots::multipliers(&out.plots[1], &c.out, &c.families).map_err(Failure::Run)?;
        if let Some((name, _)) = set_axis(&cfg) {
            let spec = config::param_spec(name).expect("a swept scalar");
            let vals: Vec<f64> = c
                .families
                .iter()
                .map(|f| {
                    let mut p = f.lane.phys.clone();
                    *(spec.field)(&mut p)
                })
                .collect();
            plots::set(&out.plots[2], &c.out, &c.overlaps, (name, &vals), true)
                .map_err(Failure::Run)?;
        }
        eprintln!(
            "plots: {}",
            out.plots
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    let events: usize = c.out.branches.iter().map(|b| b.events.len()).sum();
    let points: usize = c.out.branches.iter().map(|b| b.points.len()).sum();
    let resumed = if c.resumed > 0 {
        format!(" ({} of them from the checkpoint)", c.resumed)
    } else {
        String::new()
    };
    eprintln!(
        "{} families{resumed}, {} branches ({points} points, {events} events, {} overlap intervals) on {backend} in {wall:.2} s ({} rounds, {} map evaluations) -> {}, {}, {}",
        c.families.len(),
        c.out.branches.len(),
        c.overlaps.len(),
        c.out.rounds,
        c.out.asks,
        out.points.display(),
        out.events.display(),
        out.overlap.display()
    );
    Ok(())
}
