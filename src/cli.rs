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

fn stop_flag() -> Arc<AtomicBool> {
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
