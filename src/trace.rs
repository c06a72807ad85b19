//! `gearlube-gpu trace`: every sample of one operating point. (Stub: see issue 5.)

use crate::cli::Failure;
use std::path::Path;

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Branch {
    Up,
    Down,
}

pub fn run(
    _config: &Path,
    _speed: f64,
    _branch: Option<Branch>,
    _cycles: u32,
    _output: &Path,
    _plot: bool,
    _force: bool,
) -> Result<(), Failure> {
    Err(Failure::Run(anyhow::anyhow!(
        "trace is not implemented yet"
    )))
}
