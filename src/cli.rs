//! The command line: parse, call the library, print. Exit status 0 on
//! success, 1 when a run fails or a check exceeds its tolerance, 2 for an
//! invalid config or command line.

use crate::config;
use crate::engine::{self, Backend};
use crate::knobs::Knobs;
use crate::report;
pub use crate::session::{Failure, open_backend_for, progress_bar, stop_flag};
use anyhow::Result;
use clap::{Args, Parser, Subcommand};
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;

#[derive(Parser)]
#[command(name = "gearlube-gpu", version, about = "Nonlinear dynamics of lubricated spur-gear pairs, thousands of operating points at once on the GPU", long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Args, Clone)]
pub struct BackendArgs {
    /// Where to integrate: the GPU when an adapter exists (auto), the GPU or fail (gpu), or the CPU's f64 RK4 (cpu)
    #[arg(long, value_enum, default_value_t = Backend::Auto)]
    pub backend: Backend,
    /// Use the adapter whose name contains this text (see `gearlube-gpu devices`)
    #[arg(long)]
    pub adapter: Option<String>,
    /// what the environment says (read here, at parsing: nothing below the
    /// CLI reads it)
    #[arg(skip = Knobs::from_env())]
    pub knobs: Knobs,
}

#[derive(Args, Clone)]
pub struct JobArgs {
    /// Continue an interrupted run from `<output>.checkpoint`
    #[arg(long)]
    pub resume: bool,
    /// Run only slice I of N (1-based) of the lanes, e.g. 3/8; join with `merge`
    #[arg(long, value_parser = parse_shard)]
    pub shard: Option<(usize, usize)>,
    /// Lanes per checkpointed block (finished blocks survive an interruption)
    #[arg(long, default_value_t = 8192)]
    pub block: usize,
    /// Also write every kept Poincaré section point, `<name>_poincare.csv`
    /// ([diagnostics] poincare_points of them per row)
    #[arg(long)]
    pub poincare: bool,
}

fn parse_shard(s: &str) -> Result<(usize, usize), String> {
    let (i, n) = s.split_once('/').ok_or("expected I/N, e.g. 2/8")?;
    let (i, n): (usize, usize) = (
        i.trim().parse().map_err(|_| "I must be a whole number")?,
        n.trim().parse().map_err(|_| "N must be a whole number")?,
    );
    if n == 0 || i == 0 || i > n {
        return Err(format!("shard {i}/{n}: need 1 <= I <= N"));
    }
    Ok((i, n))
}

fn parse_pair(s: &str) -> Result<(f64, f64), String> {
    let (a, b) = s
        .split_once(',')
        .ok_or("expected DTE,RATE, e.g. 2.05e-4,0.03")?;
    let x = |t: &str| {
        t.trim()
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or(format!("{t:?} is not a number"))
    };
    Ok((x(a)?, x(b)?))
}

#[derive(Subcommand)]
pub enum Command {
    /// Run every combination of the [grid] axes, each from static equilibrium (or from every [starts] state: the attractor census); one CSV row per instance (per attractor with [starts])
    Grid(GridArgs),
    /// Join shard outputs (`--shard I/N`) into the file a single run would have written
    Merge(MergeArgs),
    /// Run a sample of the grid on the GPU and on the CPU's adaptive RK45 (f64) and compare
    Check(CheckArgs),
    /// Speed sweeps with continuation over the [sweep] table: each lane walks its speeds up (or down) carrying its state; writes rows, a jumps summary and, with --plot, figures
    Sweep(SweepArgs),
    /// Every periodic branch of each [branches] family followed in speed, stable or not: folds, period doublings (switched onto up to max_period), tori and grazings located; the overlap where two stable orbits coexist
    Branches(BranchesArgs),
    /// One periodic orbit refined by shooting from a guess (stable or not), printed with its Floquet multipliers; its one-period trace as CSV and, with --plot, the phase plane
    Orbit(OrbitArgs),
    /// Time series of one operating point (per model of the config): every sample of N mesh cycles
    Trace(TraceArgs),
    /// The basins of attraction of one operating point: an N x N grid of starts over [starts] dte_range x rate_range, sorted into attractors; CSV of every start and, with --plot, the basin image
    Basins(BasinsArgs),
    /// Instance-steps/s per backend and precision on this machine, the
    /// GPU/CPU ratio in the same run, and the work per step
    Bench(BenchArgs),
    /// List the GPU adapters wgpu can see
    Devices,
}

/// `grid`'s arguments.
#[derive(clap::Args)]
pub struct GridArgs {
    /// TOML config (see configs/ and the README's config reference)
    pub config: PathBuf,
    /// Output CSV; a manifest `<name>.manifest.json` is written beside it
    #[arg(short, long, default_value = "results.csv")]
    pub output: PathBuf,
    #[command(flatten)]
    pub backend: BackendArgs,
    /// Overwrite an existing output
    #[arg(long)]
    pub force: bool,
    /// Write PNG plots beside the CSV (a two-axis grid: the period map)
    #[arg(long)]
    pub plot: bool,
    /// With [starts]: every instance, not one row per attractor
    #[arg(long)]
    pub all_starts: bool,
    /// The rows' file format: CSV, or Apache Parquet (plain grids: not
    /// with [starts], --plot or --poincare)
    #[arg(long, value_enum, default_value_t = report::stream::Format::Csv)]
    pub format: report::stream::Format,
    #[command(flatten)]
    pub job: JobArgs,
}

/// `merge`'s arguments.
#[derive(clap::Args)]
pub struct MergeArgs {
    /// Shard CSVs, any order; their manifests must sit beside them
    pub shards: Vec<PathBuf>,
    #[arg(short, long)]
    pub output: PathBuf,
    #[arg(long)]
    pub force: bool,
}

/// `check`'s arguments.
#[derive(clap::Args)]
pub struct CheckArgs {
    pub config: PathBuf,
    /// How many grid instances to compare (spread evenly over the grid)
    #[arg(long, default_value_t = 8)]
    pub samples: usize,
    /// Use the adapter whose name contains this text
    #[arg(long)]
    pub adapter: Option<String>,
}

/// `sweep`'s arguments.
#[derive(clap::Args)]
pub struct SweepArgs {
    pub config: PathBuf,
    /// Output CSV; `<name>_jumps.csv` and `<name>.manifest.json` are written beside it
    #[arg(short, long, default_value = "sweep.csv")]
    pub output: PathBuf,
    #[command(flatten)]
    pub backend: BackendArgs,
    /// Overwrite existing outputs
    #[arg(long)]
    pub force: bool,
    /// Write PNG plots beside the CSV
    #[arg(long)]
    pub plot: bool,
    /// Also write SVG versions of the plots
    #[arg(long)]
    pub svg: bool,
    #[command(flatten)]
    pub job: JobArgs,
}

/// `branches`'s arguments.
#[derive(clap::Args)]
pub struct BranchesArgs {
    pub config: PathBuf,
    /// Output CSV, one row per continuation point; `<name>_events.csv`, `<name>_overlap.csv` and a manifest beside it
    #[arg(short, long, default_value = "branches.csv")]
    pub output: PathBuf,
    #[command(flatten)]
    pub backend: BackendArgs,
    /// Draw ODTE against speed (`<name>_odte.png`), the multipliers (`<name>_multipliers.png`) and, over a swept axis, the bifurcation set (`<name>_set.png`)
    #[arg(long)]
    pub plot: bool,
    /// Overwrite existing outputs
    #[arg(long)]
    pub force: bool,
    /// A sweep's CSV of the same families: its rows on the ODTE plot, and how many of its periodic rows lie on a stable branch
    #[arg(long)]
    pub compare: Option<PathBuf>,
    /// Follow only slice I of N (1-based) of the families, e.g. 3/8; join with `merge`
    #[arg(long, value_parser = parse_shard)]
    pub shard: Option<(usize, usize)>,
    /// Go on from the checkpoint an interrupted run left beside the output (its finished families are not followed again)
    #[arg(long)]
    pub resume: bool,
}

/// The operating point of a one-point command (orbit, trace, basins): the
/// config and the pinion speed.
#[derive(clap::Args)]
pub struct PointArgs {
    pub config: PathBuf,
    /// Pinion speed (rpm)
    #[arg(long)]
    pub speed: f64,
}

/// `orbit`'s arguments.
#[derive(clap::Args)]
pub struct OrbitArgs {
    #[command(flatten)]
    pub point: PointArgs,
    /// The guess at mesh phase 0: DTE (m, not its deviation) and its rate (m/s); default the window's last section point from static equilibrium
    #[arg(long, value_parser = parse_pair, allow_hyphen_values = true)]
    pub start: Option<(f64, f64)>,
    /// The period in mesh cycles (default: the window's, or 1 with --start)
    #[arg(long)]
    pub period: Option<u32>,
    #[arg(short, long, default_value = "orbit.csv")]
    pub output: PathBuf,
    #[command(flatten)]
    pub backend: BackendArgs,
    /// Draw the orbit in the phase plane, `<name>_phase.png`
    #[arg(long)]
    pub plot: bool,
    /// Overwrite existing outputs
    #[arg(long)]
    pub force: bool,
}

/// `trace`'s arguments.
#[derive(clap::Args)]
pub struct TraceArgs {
    #[command(flatten)]
    pub point: PointArgs,
    /// Reach the point by a sweep's up or down branch instead of from static equilibrium
    #[arg(long, value_enum)]
    pub branch: Option<crate::trace::Branch>,
    /// Mesh cycles to record after the discard
    #[arg(long, default_value_t = 20)]
    pub cycles: u32,
    #[arg(short, long, default_value = "trace.csv")]
    pub output: PathBuf,
    /// Write PNG plots beside the CSV
    #[arg(long)]
    pub plot: bool,
    /// Overwrite existing outputs
    #[arg(long)]
    pub force: bool,
}

/// `basins`'s arguments.
#[derive(clap::Args)]
pub struct BasinsArgs {
    #[command(flatten)]
    pub point: PointArgs,
    /// Starts a side (N x N in one pass)
    #[arg(long, default_value_t = 64)]
    pub resolution: u32,
    #[arg(short, long, default_value = "basins.csv")]
    pub output: PathBuf,
    #[command(flatten)]
    pub backend: BackendArgs,
    /// Write the basin image `<name>.png` beside the CSV
    #[arg(long)]
    pub plot: bool,
    /// Overwrite existing outputs
    #[arg(long)]
    pub force: bool,
}

/// `bench`'s arguments.
#[derive(clap::Args)]
pub struct BenchArgs {
    /// Models to measure (DNF, DWF, MNF, MWF; repeat the flag)
    #[arg(long = "model", default_values_t = ["DNF".to_string(), "MWF".to_string()])]
    pub models: Vec<String>,
    /// Instances per measurement (repeat the flag)
    #[arg(long = "instances", default_values_t = [16384usize, 131072])]
    pub instances: Vec<usize>,
    /// Samples per instance (half discarded), the same at every N
    #[arg(long, default_value_t = 2000)]
    pub samples: u32,
    #[command(flatten)]
    pub backend: BackendArgs,
    /// GPU precision (f32, f64; repeat the flag); f64 where the adapter offers it
    #[arg(long = "precision", default_values_t = ["f32".to_string(), "f64".to_string()])]
    pub precisions: Vec<String>,
    /// Timed runs per measurement (min and median reported)
    #[arg(long, default_value_t = 3)]
    pub repeat: usize,
    /// Print the report as JSON on stdout (the fields the README lists), the table on stderr
    #[arg(long)]
    pub json: bool,
    /// Stepping scheme of every measurement
    #[arg(long, value_enum, default_value_t = SteppingArg::MeshLocked)]
    pub stepping: SteppingArg,
    /// Contact events (stepped, located; repeat the flag: each measured, located against stepped in the same run)
    #[arg(long = "contact-events", value_enum, default_values_t = [EventsArg::Located])]
    pub contact_events: Vec<EventsArg>,
    /// The instances measured: spread (η 0.25, 1000–7000 rpm), impacting (the census's box of starts over the viscosity–speed map), contact (flanks never part)
    #[arg(long, value_enum, default_value_t = crate::bench::Grid::Spread)]
    pub grid: crate::bench::Grid,
}

/// `bench --stepping`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum SteppingArg {
    SampleLocked,
    MeshLocked,
}

impl From<SteppingArg> for crate::stepping::Stepping {
    fn from(s: SteppingArg) -> Self {
        match s {
            SteppingArg::SampleLocked => crate::stepping::Stepping::SampleLocked,
            SteppingArg::MeshLocked => crate::stepping::Stepping::MeshLocked,
        }
    }
}

/// `bench --contact-events`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum EventsArg {
    Stepped,
    Located,
}

impl From<EventsArg> for crate::stepping::ContactEvents {
    fn from(e: EventsArg) -> Self {
        match e {
            EventsArg::Stepped => crate::stepping::ContactEvents::Stepped,
            EventsArg::Located => crate::stepping::ContactEvents::Located,
        }
    }
}

/// A grid or sweep job from the command line (`job::Job`): a progress bar,
/// SIGINT and SIGTERM as its stop, its warnings on stderr.
#[allow(clippy::too_many_arguments)]
fn run_job(
    cfg: &config::Config,
    lanes: Vec<crate::schedule::Lane>,
    command: &str,
    output: &Path,
    b: &BackendArgs,
    force: bool,
    job: &JobArgs,
    group: usize,
    stream: Option<(&[&'static str], report::stream::Format)>,
    asks: engine::Asks,
) -> Result<
    (
        Vec<crate::schedule::Lane>,
        engine::Outcome,
        report::manifest::Manifest,
    ),
    Failure,
> {
    let pb = progress_bar(0, command);
    let stop = stop_flag();
    let progress = |d: u64, t: u64| {
        pb.set_length(t);
        pb.set_position(d);
    };
    let j = crate::job::Job {
        cfg,
        command,
        output: Some(output),
        backend: b.backend,
        adapter: b.adapter.as_deref(),
        knobs: &b.knobs,
        force,
        resume: job.resume,
        shard: job.shard,
        block: job.block,
        group,
        stream,
        frame: None,
        asks,
    };
    let done = j.run(
        lanes,
        &crate::job::Hooks {
            progress: &progress,
            stop: &|| stop.load(Ordering::SeqCst),
            warn: &|w| eprintln!("warning: {w}"),
        },
    );
    pb.finish_and_clear();
    let d = done?;
    Ok((d.lanes, d.outcome, d.manifest))
}

/// The rows CSV (and with --poincare the section points) of a finished run.
fn write_rows(
    cfg: &config::Config,
    output: &Path,
    lanes: &[crate::schedule::Lane],
    out: &engine::Outcome,
    extra: &[&'static str],
    sweep: bool,
    job: &JobArgs,
) -> Result<(), Failure> {
    let layout = report::csv_out::Layout::new(extra, sweep, &cfg.sim.diag, out.info.rows_f32());
    report::write_atomic(output, &report::csv_out::render(lanes, &out.rows, &layout)?)?;
    if job.poincare {
        report::write_atomic(
            &report::sibling(output, "_poincare.csv"),
            &report::csv_out::render_sections(lanes, &out.rows, &layout)?,
        )?;
    }
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn grid(
    config: &Path,
    output: &Path,
    b: &BackendArgs,
    force: bool,
    plot: bool,
    all_starts: bool,
    format: report::stream::Format,
    job: &JobArgs,
) -> Result<(), Failure> {
    let cfg = config::load(config)?;
    let k = cfg.starts.count as usize;
    let census = k > 1;
    if all_starts && !census {
        return Err(crate::api::all_starts_error(&cfg));
    }
    let asks = engine::Asks {
        sections: job.poincare,
        orbits: census,
    };
    // rows straight to the file as blocks finish, unless something after
    // the run needs them all (the census, plots, section points)
    let streamed = !census && !plot && !job.poincare;
    if format == report::stream::Format::Parquet && !streamed {
        return Err(usage(
            "--format",
            "parquet holds a plain grid's rows: not with [starts], --plot or --poincare".into(),
        ));
    }
    let axes = cfg.grid.clone().unwrap_or_default();
    let extra = crate::schedule::extra_columns(&axes);
    let t_lanes = std::time::Instant::now();
    let lanes = crate::schedule::grid_lanes(&cfg)?;
    if !b.knobs.unsafe_chunk {
        crate::engine::validate_chunk(&cfg, &lanes)?;
    }
    let lanes_s = t_lanes.elapsed().as_secs_f64();
    if job.poincare {
        report::check_writable(
            &report::sibling(output, "_poincare.csv"),
            force || job.resume,
        )?;
    }
    let (lanes, out, mut man) = run_job(
        &cfg,
        lanes,
        "grid",
        output,
        b,
        force || job.resume,
        job,
        k,
        streamed.then_some((&extra[..], format)),
        asks,
    )?;
    if let Some(t) = man.timings_s.as_mut() {
        t.build_lanes = Some(lanes_s);
    }
    let mut census_rows = None;
    if census {
        let layout =
            report::csv_out::Layout::new(&extra, false, &cfg.sim.diag, out.info.rows_f32());
        let (frame, c, rows, json) =
            crate::api::census_table(&lanes, &out.rows, k, all_starts, &layout);
        report::write_atomic(output, frame.csv().as_bytes())?;
        if job.poincare {
            report::write_atomic(
                &report::sibling(output, "_poincare.csv"),
                &report::csv_out::render_sections(&lanes, &out.rows, &layout)?,
            )?;
        }
        man.rows = rows as u64;
        man.rest.insert("census".into(), json);
        census_rows = Some(c);
    } else if !streamed {
        write_rows(&cfg, output, &lanes, &out, &extra, false, job)?;
    }
    report::write_manifest(output, &man)?;
    std::fs::remove_file(report::checkpoint::path_for(output)).ok();
    if plot {
        for f in report::plots::grid_plots(
            output,
            &cfg,
            &axes,
            &lanes,
            &out.rows,
            census_rows.as_deref(),
        )? {
            eprintln!("plot: {}", f.display());
        }
    }
    let bad = man.rows_not_ok.unwrap_or(0);
    match &census_rows {
        Some(c) => eprintln!(
            "{} points x {k} starts {} -> {} ({} attractors, {} instances not ok)",
            c.len(),
            out.info.summary(),
            output.display(),
            c.iter().map(|p| p.attractors.len()).sum::<usize>(),
            bad
        ),
        None => eprintln!(
            "{} instances {} -> {} ({} not ok)",
            lanes.len(),
            out.info.summary(),
            output.display(),
            bad
        ),
    }
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn sweep(
    config: &Path,
    output: &Path,
    b: &BackendArgs,
    force: bool,
    plot: bool,
    svg: bool,
    job: &JobArgs,
) -> Result<(), Failure> {
    let cfg = config::load(config)?;
    // the bifurcation diagram is drawn from the section points
    let asks = engine::Asks {
        sections: job.poincare || (plot && cfg.sim.diag.poincare_points > 0),
        orbits: false,
    };
    if cfg.sweep.is_some() && cfg.starts.count > 1 {
        eprintln!(
            "warning: [starts] is for grid and basins; a sweep continues one state per lane from static equilibrium"
        );
    }
    let lanes = crate::schedule::sweep_lanes(&cfg)?;
    if !b.knobs.unsafe_chunk {
        crate::engine::validate_chunk(&cfg, &lanes)?;
    }
    let sw = cfg.sweep.as_ref().expect("sweep_lanes checked it");
    let jumps_path = report::sibling(output, "_jumps.csv");
    report::check_writable(&jumps_path, force || job.resume)?;
    if job.poincare {
        report::check_writable(
            &report::sibling(output, "_poincare.csv"),
            force || job.resume,
        )?;
    }
    // a point's up and down lanes stay in one shard, so its jumps are whole
    let group = sw.directions.len();
    let (lanes, out, man) = run_job(
        &cfg,
        lanes,
        "sweep",
        output,
        b,
        force || job.resume,
        job,
        group,
        None,
        asks,
    )?;
    let extra = crate::schedule::extra_columns(&sw.axes);
    write_rows(&cfg, output, &lanes, &out, &extra, true, job)?;
    let jumps = report::jumps::summarize(&lanes, &out.rows, sw.overlap_tolerance);
    let first_lane = man.shard().map(|s| s.first_lane).unwrap_or(0) as usize;
    report::write_atomic(
        &jumps_path,
        &report::jumps::render(&jumps, &lanes, &extra, first_lane)?,
    )?;
    report::write_manifest(output, &man)?;
    std::fs::remove_file(report::checkpoint::path_for(output)).ok();
    if plot {
        for f in report::plots::sweep_plots(output, &cfg, &lanes, &out.rows, &jumps, &extra, svg)? {
            eprintln!("plot: {}", f.display());
        }
    }
    eprintln!(
        "{} lanes x {} speeds {} -> {}, {}",
        lanes.len(),
        sw.speeds.len(),
        out.info.summary(),
        output.display(),
        jumps_path.display()
    );
    Ok(())
}

fn usage(key: &str, message: String) -> Failure {
    Failure::Config(config::ConfigError {
        file: "command line".into(),
        key: key.into(),
        message,
    })
}

#[allow(clippy::too_many_arguments)]
fn bench(
    models: &[String],
    instances: &[usize],
    samples: u32,
    b: &BackendArgs,
    precisions: &[String],
    repeat: usize,
    json: bool,
    stepping: crate::stepping::Stepping,
    events: &[crate::stepping::ContactEvents],
    grid: crate::bench::Grid,
) -> Result<(), Failure> {
    let (models, precisions) = crate::bench::parse_args(models, precisions, instances, samples)
        .map_err(|(arg, message)| {
            use crate::bench::Arg;
            let key = match arg {
                Arg::Model => "--model",
                Arg::Precision => "--precision",
                Arg::Instances => "--instances",
                Arg::Samples => "--samples",
            };
            usage(key, message)
        })?;
    let spec = crate::bench::Spec {
        models,
        instances: instances.to_vec(),
        samples,
        backend: b.backend,
        precisions,
        repeat,
        adapter: b.adapter.clone(),
        stepping,
        events: events.to_vec(),
        grid,
        knobs: b.knobs.clone(),
    };
    let stop = stop_flag();
    let report = crate::bench::run(
        &spec,
        &crate::bench::Hooks {
            progress: &|e| {
                eprintln!(
                    "bench: {}: {:.3e} instance-steps/s",
                    e.label(),
                    e.steps_per_s
                )
            },
            stop: &|| stop.load(Ordering::SeqCst),
            warn: &|w| eprintln!("warning: {w}"),
        },
    )?;
    if json {
        // the JSON on stdout, the table of the same measurements on stderr
        println!(
            "{}",
            serde_json::to_string_pretty(&report).map_err(anyhow::Error::from)?
        );
        eprint!("{}", crate::bench::table(&report));
    } else {
        print!("{}", crate::bench::table(&report));
    }
    Ok(())
}

fn devices() -> Result<(), Failure> {
    crate::gpu::context::quiet_loader();
    let list = crate::gpu::context::list();
    if list.is_empty() {
        println!("no GPU adapters found (the CPU path is still available: --backend cpu)");
    }
    for (i, d) in list.iter().enumerate() {
        println!(
            "{}{i}: {} | backend {} | type {} | SHADER_F64 {} | {}",
            if i == 0 { "*" } else { " " },
            d.name,
            d.backend,
            d.device_type,
            if d.shader_f64 { "yes" } else { "no" },
            d.driver
        );
    }
    Ok(())
}

pub fn run(cli: Cli) -> i32 {
    crate::gpu::context::quiet_loader();
    // every command that runs the engine takes SIGINT and SIGTERM as its
    // stop from the start, whatever the signals' disposition it inherited:
    // a job started with `&` by a script has SIGINT ignored, and would
    // otherwise run to its end through Ctrl-C. merge and devices keep the
    // default (a signal ends them at once: they have nothing to keep).
    if !matches!(cli.command, Command::Merge(_) | Command::Devices) {
        stop_flag();
    }
    let r = cli.command.run();
    match r {
        Ok(()) => 0,
        Err(f) => {
            eprintln!("{}", f.line());
            f.exit_code()
        }
    }
}

impl Command {
    /// The command, run: each its own arguments' `run`.
    fn run(&self) -> Result<(), Failure> {
        match self {
            Command::Grid(a) => a.run(),
            Command::Merge(a) => a.run(),
            Command::Check(a) => a.run(),
            Command::Sweep(a) => a.run(),
            Command::Branches(a) => a.run(),
            Command::Orbit(a) => a.run(),
            Command::Trace(a) => a.run(),
            Command::Basins(a) => a.run(),
            Command::Bench(a) => a.run(),
            Command::Devices => devices(),
        }
    }
}

impl GridArgs {
    fn run(&self) -> Result<(), Failure> {
        let GridArgs {
            config,
            output,
            backend,
            force,
            plot,
            all_starts,
            format,
            job,
        } = self;
        grid(
            config,
            output,
            backend,
            *force,
            *plot,
            *all_starts,
            *format,
            job,
        )
    }
}

impl MergeArgs {
    fn run(&self) -> Result<(), Failure> {
        let MergeArgs {
            shards,
            output,
            force,
        } = self;
        crate::report::merge::run(shards, output, *force)
    }
}

impl CheckArgs {
    fn run(&self) -> Result<(), Failure> {
        let CheckArgs {
            config,
            samples,
            adapter,
        } = self;
        crate::check::run(config, *samples, adapter.as_deref(), &Knobs::from_env())
    }
}

impl SweepArgs {
    fn run(&self) -> Result<(), Failure> {
        let SweepArgs {
            config,
            output,
            backend,
            force,
            plot,
            svg,
            job,
        } = self;
        sweep(config, output, backend, *force, *plot, *svg, job)
    }
}

impl BranchesArgs {
    fn run(&self) -> Result<(), Failure> {
        let BranchesArgs {
            config,
            output,
            backend,
            plot,
            force,
            compare,
            shard,
            resume,
        } = self;
        crate::branches_command::run(&crate::branches_command::Request {
            config,
            output,
            backend: backend.backend,
            adapter: backend.adapter.as_deref(),
            knobs: &backend.knobs,
            plot: *plot,
            force: *force,
            compare: compare.as_deref(),
            shard: *shard,
            resume: *resume,
        })
    }
}

impl OrbitArgs {
    fn run(&self) -> Result<(), Failure> {
        let OrbitArgs {
            point: PointArgs { config, speed },
            start,
            period,
            output,
            backend,
            plot,
            force,
        } = self;
        crate::orbit_command::run(&crate::orbit_command::Request {
            config,
            speed: *speed,
            start: *start,
            period: *period,
            output,
            backend: backend.backend,
            adapter: backend.adapter.as_deref(),
            knobs: &backend.knobs,
            plot: *plot,
            force: *force,
        })
    }
}

impl TraceArgs {
    fn run(&self) -> Result<(), Failure> {
        let TraceArgs {
            point: PointArgs { config, speed },
            branch,
            cycles,
            output,
            plot,
            force,
        } = self;
        crate::trace::run(config, *speed, *branch, *cycles, output, *plot, *force)
    }
}

impl BasinsArgs {
    fn run(&self) -> Result<(), Failure> {
        let BasinsArgs {
            point: PointArgs { config, speed },
            resolution,
            output,
            backend,
            plot,
            force,
        } = self;
        crate::basins::run(
            config,
            *speed,
            *resolution,
            output,
            backend.backend,
            backend.adapter.as_deref(),
            &backend.knobs,
            *plot,
            *force,
        )
    }
}

impl BenchArgs {
    fn run(&self) -> Result<(), Failure> {
        let BenchArgs {
            models,
            instances,
            samples,
            backend,
            precisions,
            repeat,
            json,
            stepping,
            contact_events,
            grid,
        } = self;
        bench(
            models,
            instances,
            *samples,
            backend,
            precisions,
            *repeat,
            *json,
            (*stepping).into(),
            &contact_events.iter().map(|&e| e.into()).collect::<Vec<_>>(),
            *grid,
        )
    }
}
