//! The commands as tables, for a program that embeds the library (the
//! Python package): each takes a parsed config and what it runs on, and
//! gives back its rows as columns (`report::frame`) with the run's
//! manifest, computed by the same code as the CLI's command and typed as
//! its Parquet file. Nothing here prints, reads the environment or writes
//! a file; progress, the stop and the warnings are the caller's hooks.

use crate::config::{self, Config, ConfigError};
use crate::engine::{self, Backend};
use crate::job::{Hooks, Job};
use crate::knobs::Knobs;
use crate::report;
use crate::report::frame::Frame;
use crate::report::trace_rows::Branch;
use crate::session::Failure;

/// What a run goes on, and how it shows itself.
pub struct Run<'a> {
    pub backend: Backend,
    pub adapter: Option<&'a str>,
    pub knobs: &'a Knobs,
    pub hooks: Hooks<'a>,
}

/// A command's result.
pub struct Table {
    pub frame: Frame,
    pub manifest: serde_json::Value,
}

/// Lanes per block when nothing is checkpointed: the CLI's default, so a
/// run's progress and stop come at the same places.
const BLOCK: usize = 8192;

/// A grid or sweep job whose rows stay in memory: no output file, no
/// checkpoint; `frame`: its rows as columns, with these extra columns.
fn in_memory<'a>(
    cfg: &'a Config,
    command: &'a str,
    r: &'a Run,
    group: usize,
    frame: Option<&'a [&'static str]>,
    asks: engine::Asks,
) -> Job<'a> {
    Job {
        cfg,
        command,
        output: None,
        backend: r.backend,
        adapter: r.adapter,
        knobs: r.knobs,
        force: false,
        resume: false,
        shard: None,
        block: BLOCK,
        group,
        stream: None,
        frame,
        asks,
    }
}

/// The census's rows and its entry in the manifest: one row per (point,
/// attractor), or with `all_starts` every instance (the CLI's grid CSV,
/// written from this table).
pub fn census_table(
    lanes: &[crate::schedule::Lane],
    rows: &[Vec<engine::Row>],
    starts: usize,
    all_starts: bool,
    layout: &report::csv_out::Layout,
) -> (
    Frame,
    Vec<report::census::PointCensus>,
    usize,
    serde_json::Value,
) {
    let t0 = std::time::Instant::now();
    let c = report::census::census(lanes, rows);
    let classify_s = t0.elapsed().as_secs_f64();
    let frame = if all_starts {
        report::csv_out::all_starts_table(lanes, rows, &c, layout)
    } else {
        report::csv_out::census_table(lanes, rows, &c, layout)
    };
    let n = frame.rows();
    let json = serde_json::json!({
        "starts_per_point": starts,
        "points": c.len(),
        "attractors": c.iter().map(|p| p.attractors.len()).sum::<usize>(),
        "classification_s": classify_s,
        "rows": if all_starts { "every instance (--all-starts)" } else { "one per (point, attractor)" },
    });
    (frame, c, n, json)
}

/// `--all-starts` without a census to show.
pub fn all_starts_error(cfg: &Config) -> Failure {
    Failure::Config(ConfigError {
        file: cfg.file.display().to_string(),
        key: "[starts] count".into(),
        message: "--all-starts needs more than one start per operating point".into(),
    })
}

/// `grid`: every combination of the `[grid]` axes, one row per instance
/// (with `[starts]` one per attractor, or every start with `all_starts`).
pub fn grid(cfg: &mut Config, all_starts: bool, r: &Run) -> Result<Table, Failure> {
    let k = cfg.starts.count as usize;
    let census = k > 1;
    if all_starts && !census {
        return Err(all_starts_error(cfg));
    }
    let asks = engine::Asks {
        sections: false,
        orbits: census,
    };
    let cfg = &*cfg;
    let axes = cfg.grid.clone().unwrap_or_default();
    let extra = crate::schedule::extra_columns(&axes);
    let lanes = crate::schedule::grid_lanes(cfg)?;
    if !r.knobs.unsafe_chunk {
        engine::validate_chunk(cfg, &lanes)?;
    }
    // a plain grid's rows become columns as blocks finish: the rows are
    // never all held at once
    let done =
        in_memory(cfg, "grid", r, k, (!census).then_some(&extra[..]), asks).run(lanes, &r.hooks)?;
    let mut man = done.manifest;
    let frame = match done.frame {
        Some(f) => f,
        None => {
            let layout = report::csv_out::Layout::new(
                &extra,
                false,
                &cfg.sim.diag,
                done.outcome.info.rows_f32(),
            );
            let (frame, _, n, json) =
                census_table(&done.lanes, &done.outcome.rows, k, all_starts, &layout);
            man.rows = n as u64;
            man.rest.insert("census".into(), json);
            frame
        }
    };
    Ok(Table {
        frame,
        manifest: man.to_json(),
    })
}

/// `sweep`: the rows of every lane (lane, speed) and the jumps summary.
pub fn sweep(cfg: &mut Config, r: &Run) -> Result<(Table, Frame), Failure> {
    if cfg.sweep.is_some() && cfg.starts.count > 1 {
        (r.hooks.warn)(
            "[starts] is for grid and basins; a sweep continues one state per lane from static equilibrium",
        );
    }
    let cfg = &*cfg;
    let lanes = crate::schedule::sweep_lanes(cfg)?;
    if !r.knobs.unsafe_chunk {
        engine::validate_chunk(cfg, &lanes)?;
    }
    let sw = cfg.sweep.as_ref().expect("sweep_lanes checked it");
    let done = in_memory(
        cfg,
        "sweep",
        r,
        sw.directions.len(),
        None,
        engine::Asks::default(),
    )
    .run(lanes, &r.hooks)?;
    let extra = crate::schedule::extra_columns(&sw.axes);
    let layout =
        report::csv_out::Layout::new(&extra, true, &cfg.sim.diag, done.outcome.info.rows_f32());
    let mut frame = Frame::for_layout(&layout);
    let items: Vec<(usize, &[engine::Row])> = done
        .outcome
        .rows
        .iter()
        .map(|r| r.as_slice())
        .enumerate()
        .collect();
    frame.push(&done.lanes, &items, &layout);
    let jumps = report::jumps::summarize(&done.lanes, &done.outcome.rows, sw.overlap_tolerance);
    let jumps = report::jumps::table(&jumps, &done.lanes, &extra, 0);
    Ok((
        Table {
            frame,
            manifest: done.manifest.to_json(),
        },
        jumps,
    ))
}

/// `trace`: every sample of `cycles` mesh cycles at `speed`, one model
/// after another (a long table with a `model` column).
pub fn trace(
    cfg: &Config,
    speed: f64,
    branch: Option<Branch>,
    cycles: u32,
    hooks: &Hooks,
) -> Result<Table, Failure> {
    let plan = crate::trace::plan(cfg, speed, branch, cycles)?;
    let t0 = std::time::Instant::now();
    let traces = crate::trace::compute(cfg, &plan, hooks.progress, hooks.stop)?;
    let wall_s = t0.elapsed().as_secs_f64();
    let man = crate::trace::manifest(
        cfg,
        &plan,
        cycles,
        std::path::Path::new("(in memory)"),
        &traces,
        wall_s,
    );
    Ok(Table {
        frame: crate::trace::table(&traces),
        manifest: man.to_json(),
    })
}

/// `basins`: `resolution` × `resolution` starts at `speed`, each with its
/// attractor; the attractors' legend in the manifest's `basins`.
pub fn basins(cfg: &mut Config, speed: f64, resolution: u32, r: &Run) -> Result<Table, Failure> {
    let lanes = crate::basins::prepare(cfg, speed, resolution, r.knobs)?;
    let cfg = &*cfg;
    let b = crate::basins::compute(
        cfg,
        lanes,
        r.backend,
        r.adapter,
        r.knobs,
        r.hooks.progress,
        r.hooks.stop,
        r.hooks.warn,
    )?;
    let mut man = b.manifest(cfg, speed, resolution, "(in memory)").to_json();
    man["basins"]["legend"] = serde_json::json!(b.legend);
    Ok(Table {
        frame: b.table(cfg),
        manifest: man,
    })
}

/// `branches`: every family's periodic branches followed in speed, as
/// three tables (the continuation points with the run's manifest, the
/// events, the overlap), the CLI's three CSVs.
pub fn branches(cfg: &mut Config, r: &Run) -> Result<(Table, Frame, Frame), Failure> {
    let cfg = &*cfg;
    // progress in thousandths: one unit per family whose branches are all
    // followed, and one more for the stable points' windows where they run
    // (`metrics = "window"`), so that it reads full only with the tables
    use crate::branches::run::Progress;
    const K: u64 = 1000;
    let families = crate::schedule::branch_families(cfg)?.len() as u64;
    let windows = cfg.branches.as_ref().is_some_and(|b| b.window_metrics);
    let total = (families + u64::from(windows)) * K;
    let d = crate::branches_command::follow_all(
        cfg,
        None,
        None,
        r.backend,
        r.adapter,
        r.knobs,
        r.hooks.stop,
        &|p| match p {
            Progress::Round { families_done, .. } => {
                (r.hooks.progress)(families_done as u64 * K, total)
            }
            Progress::Windows { samples, total: n } => {
                (r.hooks.progress)(families * K + samples * K / n.max(1), total)
            }
        },
        r.hooks.warn,
    )?;
    // a run with no stable point has no windows to report
    (r.hooks.progress)(total, total);
    let extra = crate::schedule::extra_columns(&cfg.branches.as_ref().expect("checked").axes);
    let (pts, evs, ovl) =
        crate::branches::tables::render(&d.c.out, &d.c.overlaps, &d.c.families, &extra);
    let man =
        crate::branches_command::manifest("(in memory)", None, cfg, &d.c, &d.backend, d.wall_s);
    Ok((
        Table {
            frame: pts,
            manifest: man,
        },
        evs,
        ovl,
    ))
}

/// `orbit`: one periodic orbit refined by shooting; its one-period trace,
/// the orbit (fixed point, multipliers, stability) in the manifest's
/// `orbit`.
pub fn orbit(
    cfg: &Config,
    speed: f64,
    start: Option<(f64, f64)>,
    period: Option<u32>,
    r: &Run,
) -> Result<Table, Failure> {
    let lane = crate::orbit_command::point(cfg, speed, period)?;
    let f = crate::orbit_command::compute(
        cfg,
        lane,
        start,
        period,
        r.backend,
        r.adapter,
        r.knobs,
        r.hooks.stop,
        r.hooks.warn,
    )?;
    let mut man = f.manifest(&cfg.file.display().to_string());
    man["orbit"]["kind"] = serde_json::json!(f.kind());
    Ok(Table {
        frame: f.table(),
        manifest: man,
    })
}

/// `check`: the comparison table; the verdict (`passed`, `failures`) and
/// the tolerances in the manifest.
pub fn check(
    cfg: &Config,
    samples: usize,
    adapter: Option<&str>,
    knobs: &Knobs,
    hooks: &Hooks,
) -> Result<Table, Failure> {
    let c = crate::check::compare(cfg, samples, adapter, knobs, hooks.stop, hooks.warn)?;
    let tol = |t: &[(&str, f64)]| {
        t.iter()
            .map(|(n, v)| (n.to_string(), serde_json::json!(v)))
            .collect::<serde_json::Map<_, _>>()
    };
    let man = serde_json::json!({
        "tool": "gearlube-gpu",
        "version": env!("CARGO_PKG_VERSION"),
        "command": "check",
        "config_file": cfg.file.display().to_string(),
        "title": c.title,
        "passed": c.failures.is_empty(),
        "failures": c.failures,
        "tolerances": tol(&crate::check::TOLERANCES),
        "chaotic_tolerances": tol(&crate::check::CHAOTIC),
        "orbits": c.orbit_lines,
    });
    Ok(Table {
        frame: c.table(),
        manifest: man,
    })
}

/// A config from its TOML text; `file` names it in messages.
pub fn config_from_toml(text: &str, file: &str) -> Result<Config, ConfigError> {
    config::parse_str(text, file)
}

/// A config from JSON in the TOML's shape (a Python dict): tables as
/// objects, arrays as arrays, numbers as numbers.
pub fn config_from_json(json: &str, file: &str) -> Result<Config, ConfigError> {
    let err = |message: String| ConfigError {
        file: file.into(),
        key: String::new(),
        message,
    };
    let value: toml::Table =
        serde_json::from_str(json).map_err(|e| err(format!("not a config: {e}")))?;
    let text = toml::to_string(&value).map_err(|e| err(format!("not a config: {e}")))?;
    config::parse_str(&text, file)
}

/// A config file's tables as JSON, after checking it is a valid config.
pub fn config_to_json(path: &std::path::Path) -> Result<String, ConfigError> {
    let cfg = config::load(path)?;
    serde_json::to_string(&cfg.raw).map_err(|e| ConfigError {
        file: path.display().to_string(),
        key: String::new(),
        message: e.to_string(),
    })
}
