//! Plots with plotters. (Stub: filled in by the sweep and trace work.)

use super::jumps::JumpSummary;
use crate::engine::Row;
use crate::schedule::Lane;
use anyhow::Result;
use std::path::{Path, PathBuf};

pub fn sweep_plots(
    _csv: &Path,
    _lanes: &[Lane],
    _rows: &[Vec<Row>],
    _jumps: &[JumpSummary],
    _extra: &[&str],
    _svg: bool,
) -> Result<Vec<PathBuf>> {
    Ok(vec![])
}
