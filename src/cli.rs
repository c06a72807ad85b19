//! The command line: parse, call the library, print. Exit status 0 on
//! success, 1 when a run fails or a check exceeds its tolerance, 2 for an
//! invalid config or command line.

use crate::config::{self, ConfigError};
use crate::engine::{self, Backend};
use crate::report;
use anyhow::Result;
use clap::{Args, Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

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
}

#[derive(Subcommand)]
pub enum Command {
    /// Run every combination of the [grid] axes, each from static equilibrium; one CSV row per instance
    Grid {
        /// TOML config (see configs/ and the README's config reference)
        config: PathBuf,
        /// Output CSV; a manifest `<name>.manifest.json` is written beside it
        #[arg(short, long, default_value = "results.csv")]
        output: PathBuf,
        #[command(flatten)]
        backend: BackendArgs,
        /// Overwrite an existing output
        #[arg(long)]
        force: bool,
    },
    /// Run a sample of the grid on the GPU and on the CPU's adaptive RK45 (f64) and compare
    Check {
        config: PathBuf,
        /// How many grid instances to compare (spread evenly over the grid)
        #[arg(long, default_value_t = 8)]
        samples: usize,
        /// Use the adapter whose name contains this text
        #[arg(long)]
        adapter: Option<String>,
    },
    /// Speed sweeps with continuation over the [sweep] table: each lane walks its speeds up (or down) carrying its state; writes rows, a jumps summary and, with --plot, figures
    Sweep {
        config: PathBuf,
        /// Output CSV; `<name>_jumps.csv` and `<name>.manifest.json` are written beside it
        #[arg(short, long, default_value = "sweep.csv")]
        output: PathBuf,
        #[command(flatten)]
        backend: BackendArgs,
        /// Overwrite existing outputs
        #[arg(long)]
        force: bool,
        /// Write PNG plots beside the CSV
        #[arg(long)]
        plot: bool,
        /// Also write SVG versions of the plots
        #[arg(long)]
        svg: bool,
    },
    /// Time series of one operating point (per model of the config): every sample of N mesh cycles
    Trace {
        config: PathBuf,
        /// Pinion speed (rpm)
        #[arg(long)]
        speed: f64,
        /// Reach the point by a sweep's up or down branch instead of from static equilibrium
        #[arg(long, value_enum)]
        branch: Option<crate::trace::Branch>,
        /// Mesh cycles to record after the discard
        #[arg(long, default_value_t = 20)]
        cycles: u32,
        #[arg(short, long, default_value = "trace.csv")]
        output: PathBuf,
        /// Write PNG plots beside the CSV
        #[arg(long)]
        plot: bool,
        /// Overwrite existing outputs
        #[arg(long)]
        force: bool,
    },
    /// List the GPU adapters wgpu can see
    Devices,
}

/// Errors that carry their own exit status.
pub enum Failure {
    Config(ConfigError),
    Run(anyhow::Error),
    Check(String),
}

impl From<ConfigError> for Failure {
    fn from(e: ConfigError) -> Self {
        Failure::Config(e)
    }
}
impl From<anyhow::Error> for Failure {
    fn from(e: anyhow::Error) -> Self {
        Failure::Run(e)
    }
}

pub fn progress_bar(total: u64, what: &str) -> ProgressBar {
    let pb = ProgressBar::new(total);
    pb.set_style(
        ProgressStyle::with_template(
            "{prefix} [{elapsed_precise}] {wide_bar} {percent}% eta {eta}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    pb.set_prefix(what.to_string());
    pb
}

pub fn stop_flag() -> Arc<AtomicBool> {
    let flag = Arc::new(AtomicBool::new(false));
    let f = flag.clone();
    let _ = ctrlc::set_handler(move || {
        if f.swap(true, Ordering::SeqCst) {
            std::process::exit(130);
        }
        eprintln!("\ninterrupt: stopping after the current chunk (Ctrl-C again to quit at once)");
    });
    flag
}

fn grid(config: &Path, output: &Path, b: &BackendArgs, force: bool) -> Result<(), Failure> {
    let cfg = config::load(config)?;
    let lanes = crate::schedule::grid_lanes(&cfg)?;
    report::check_writable(output, force)?;
    let gpu = engine::open_backend(b.backend, b.adapter.as_deref(), cfg.sim.precision)?;
    let per = cfg.sim.discard as u64 + cfg.sim.average as u64;
    let pb = progress_bar(lanes.len() as u64 * per, "grid");
    let stop = stop_flag();
    let progress = |d: u64, _t: u64| pb.set_position(d);
    let out = engine::execute(&lanes, &cfg.sim, gpu.as_ref(), &progress, &|| {
        stop.load(Ordering::SeqCst)
    })?;
    pb.finish_and_clear();
    let extra = crate::schedule::extra_columns(cfg.grid.as_deref().unwrap_or(&[]));
    report::write_atomic(
        output,
        &report::csv_out::render(&lanes, &out.rows, &extra, false)?,
    )?;
    let man = report::manifest::build(
        &cfg,
        "grid",
        &output.display().to_string(),
        lanes.len(),
        lanes.len(),
        &out.info,
    );
    let mpath = report::sibling(output, ".manifest.json");
    report::write_atomic(
        &mpath,
        serde_json::to_string_pretty(&man)
            .map_err(anyhow::Error::from)?
            .as_bytes(),
    )?;
    let bad = out
        .rows
        .iter()
        .flatten()
        .filter(|r| r.status != engine::Status::Ok)
        .count();
    eprintln!(
        "{} instances on {} ({}) in {:.2} s, {:.3e} instance-steps/s -> {} ({} not ok)",
        lanes.len(),
        out.info
            .adapter
            .as_ref()
            .map(|a| a.name.clone())
            .unwrap_or_else(|| "CPU".into()),
        out.info.precision,
        out.info.wall_s,
        out.info.instance_steps_per_s,
        output.display(),
        bad
    );
    Ok(())
}

fn sweep(
    config: &Path,
    output: &Path,
    b: &BackendArgs,
    force: bool,
    plot: bool,
    svg: bool,
) -> Result<(), Failure> {
    let cfg = config::load(config)?;
    let lanes = crate::schedule::sweep_lanes(&cfg)?;
    let sw = cfg.sweep.as_ref().expect("sweep_lanes checked it");
    let jumps_path = report::sibling(output, "_jumps.csv");
    report::check_writable(output, force)?;
    report::check_writable(&jumps_path, force)?;
    let gpu = engine::open_backend(b.backend, b.adapter.as_deref(), cfg.sim.precision)?;
    let per = cfg.sim.discard as u64 + cfg.sim.average as u64;
    let total: u64 = lanes.iter().map(|l| l.speeds.len() as u64 * per).sum();
    let pb = progress_bar(total, "sweep");
    let stop = stop_flag();
    let progress = |d: u64, _t: u64| pb.set_position(d);
    let out = engine::execute(&lanes, &cfg.sim, gpu.as_ref(), &progress, &|| {
        stop.load(Ordering::SeqCst)
    })?;
    pb.finish_and_clear();
    let extra = crate::schedule::extra_columns(&sw.axes);
    report::write_atomic(
        output,
        &report::csv_out::render(&lanes, &out.rows, &extra, true)?,
    )?;
    let jumps = report::jumps::summarize(&lanes, &out.rows, sw.overlap_tolerance);
    report::write_atomic(&jumps_path, &report::jumps::render(&jumps, &extra)?)?;
    let rows: usize = out.rows.iter().map(|r| r.len()).sum();
    let man = report::manifest::build(
        &cfg,
        "sweep",
        &output.display().to_string(),
        lanes.len(),
        rows,
        &out.info,
    );
    report::write_atomic(
        &report::sibling(output, ".manifest.json"),
        serde_json::to_string_pretty(&man)
            .map_err(anyhow::Error::from)?
            .as_bytes(),
    )?;
    if plot {
        for f in report::plots::sweep_plots(output, &lanes, &out.rows, &jumps, &extra, svg)? {
            eprintln!("plot: {}", f.display());
        }
    }
    eprintln!(
        "{} lanes x {} speeds on {} ({}) in {:.2} s, {:.3e} instance-steps/s -> {}, {}",
        lanes.len(),
        sw.speeds.len(),
        out.info
            .adapter
            .as_ref()
            .map(|a| a.name.clone())
            .unwrap_or_else(|| "CPU".into()),
        out.info.precision,
        out.info.wall_s,
        out.info.instance_steps_per_s,
        output.display(),
        jumps_path.display()
    );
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
    let r = match &cli.command {
        Command::Grid {
            config,
            output,
            backend,
            force,
        } => grid(config, output, backend, *force),
        Command::Check {
            config,
            samples,
            adapter,
        } => crate::check::run(config, *samples, adapter.as_deref()),
        Command::Sweep {
            config,
            output,
            backend,
            force,
            plot,
            svg,
        } => sweep(config, output, backend, *force, *plot, *svg),
        Command::Trace {
            config,
            speed,
            branch,
            cycles,
            output,
            plot,
            force,
        } => crate::trace::run(config, *speed, *branch, *cycles, output, *plot, *force),
        Command::Devices => devices(),
    };
    match r {
        Ok(()) => 0,
        Err(Failure::Config(e)) => {
            eprintln!("error: {e}");
            2
        }
        Err(Failure::Run(e)) => {
            eprintln!("error: {e:#}");
            1
        }
        Err(Failure::Check(s)) => {
            eprintln!("check failed: {s}");
            1
        }
    }
}
