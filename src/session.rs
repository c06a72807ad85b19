//! What every command shares beneath the command line: the error type that
//! carries its exit status, the progress bar, the Ctrl-C flag, and opening
//! the backend a config asks for. `cli` (the only user of clap) and the
//! command modules (`check`, `trace`, `report::merge`) build on it; it
//! imports neither.

use crate::config::{self, ConfigError};
use crate::engine::{self, Backend};
use indicatif::{ProgressBar, ProgressStyle};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// Errors that carry their own exit status.
pub enum Failure {
    Config(ConfigError),
    Run(anyhow::Error),
    Check(String),
}

impl Failure {
    /// The exit status the README promises: 2 for an invalid config, 1 for a
    /// failed run or check, 130 for an interrupted one.
    pub fn exit_code(&self) -> i32 {
        match self {
            Failure::Config(_) => 2,
            Failure::Run(e) if e.to_string().starts_with("interrupted") => 130,
            Failure::Run(_) | Failure::Check(_) => 1,
        }
    }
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

/// Opens the backend; an adapter without f64 for `precision = "f64"` is a
/// config error naming the key.
pub fn open_backend_for(
    cfg: &config::Config,
    backend: Backend,
    adapter: Option<&str>,
) -> Result<Option<crate::gpu::Gpu>, Failure> {
    engine::open_backend(backend, adapter, cfg.sim.precision).map_err(|e| {
        match e.downcast_ref::<crate::gpu::context::NoShaderF64>() {
            Some(n) => Failure::Config(ConfigError {
                file: cfg.file.display().to_string(),
                key: "[simulation] precision".into(),
                message: n.0.clone(),
            }),
            None => Failure::Run(e),
        }
    })
}
