//! What every command shares beneath the command line: the error type that
//! carries its exit status, the progress bar, the Ctrl-C flag, and opening
//! the backend a config asks for. `cli` (the only user of clap) and the
//! command modules (`check`, `trace`, `report::merge`) build on it; it
//! imports neither.

use crate::config::{self, ConfigError};
use crate::engine::{self, Backend};
use indicatif::{ProgressBar, ProgressStyle};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

/// Errors that carry their own exit status. Displayed as the CLI prints
/// them after its "error: " (a failed check says so itself); a run's error
/// with its chain of causes.
#[derive(Debug, thiserror::Error)]
pub enum Failure {
    #[error("{0}")]
    Config(#[source] ConfigError),
    #[error("{0:#}")]
    Run(anyhow::Error),
    #[error("check failed: {0}")]
    Check(String),
    /// Inputs that do not fit together (e.g. shards of different runs):
    /// like an invalid config, nothing was computed.
    #[error("{0}")]
    Input(String),
}

impl Failure {
    /// "error: " before what it says, except for a failed check.
    pub fn line(&self) -> String {
        match self {
            Failure::Check(_) => self.to_string(),
            _ => format!("error: {self}"),
        }
    }

    /// The exit status the README promises: 2 for an invalid config or
    /// input, 1 for a failed run or check, 128 + the signal for a run
    /// stopped by SIGINT (130) or SIGTERM (143).
    pub fn exit_code(&self) -> i32 {
        match self {
            Failure::Config(_) | Failure::Input(_) => 2,
            Failure::Run(e) if e.downcast_ref::<crate::stop::Interrupted>().is_some() => {
                crate::stop::exit_status()
            }
            Failure::Run(_) | Failure::Check(_) => 1,
        }
    }
}

/// A command line that does not fit what is on disk, found before
/// anything runs: an output kept without `--force`, a checkpoint of another
/// run given to `--resume`. Raised where the files are looked at (below
/// `Failure`, as an `anyhow::Error`); a `Failure` made of it is `Input`,
/// exit 2, as a config that does not fit.
#[derive(Debug)]
pub struct Refused(pub String);

impl std::fmt::Display for Refused {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for Refused {}

impl From<ConfigError> for Failure {
    fn from(e: ConfigError) -> Self {
        Failure::Config(e)
    }
}
impl From<anyhow::Error> for Failure {
    fn from(e: anyhow::Error) -> Self {
        match e.downcast::<Refused>() {
            Ok(r) => Failure::Input(r.0),
            Err(e) => Failure::Run(e),
        }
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

/// The flag the engine polls between chunks, set by SIGINT or SIGTERM.
pub fn stop_flag() -> Arc<AtomicBool> {
    crate::stop::flag()
}

/// Opens the backend; an adapter without f64 for `precision = "f64"` is a
/// config error naming the key.
pub fn open_backend_for(
    cfg: &config::Config,
    backend: Backend,
    adapter: Option<&str>,
    knobs: &crate::knobs::Knobs,
) -> Result<Option<crate::gpu::Gpu>, Failure> {
    open_backend_warned(cfg, backend, adapter, knobs, &|w| eprintln!("warning: {w}"))
}

/// `open_backend_for`, telling `warn` when `auto` falls back to the CPU.
pub fn open_backend_warned(
    cfg: &config::Config,
    backend: Backend,
    adapter: Option<&str>,
    knobs: &crate::knobs::Knobs,
    warn: &dyn Fn(&str),
) -> Result<Option<crate::gpu::Gpu>, Failure> {
    let (gpu, warning) =
        engine::open_backend(backend, adapter, cfg.sim.precision, knobs).map_err(|e| {
            match e.downcast_ref::<crate::gpu::context::NoShaderF64>() {
                Some(n) => Failure::Config(ConfigError {
                    file: cfg.file.display().to_string(),
                    key: "[simulation] precision".into(),
                    message: n.0.clone(),
                }),
                None => Failure::Run(e),
            }
        })?;
    if let Some(w) = warning {
        warn(&w);
    }
    Ok(gpu)
}
