//! What is written: CSV rows, the JSON manifest beside them, plots.

pub mod census;
pub(crate) mod chart;
pub mod checkpoint;
pub mod columns;
pub mod csv_out;
pub mod dynamics_plots;
pub mod fastnum;
pub mod frame;
pub mod jumps;
pub mod manifest;
pub mod merge;
pub mod orbit_plot;
pub mod parquet_out;
pub mod plots;
pub mod stream;
pub mod trace_plots;
pub mod trace_rows;

use anyhow::{Context, Result};
use std::path::{Path, PathBuf};

/// `results.csv` -> `results.manifest.json` (and the like for other files).
pub fn sibling(path: &Path, suffix: &str) -> PathBuf {
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_else(|| "results".into());
    path.with_file_name(format!("{stem}{suffix}"))
}

/// The run manifest beside `output` (`<name>.manifest.json`), atomically.
pub fn write_manifest(output: &Path, man: &manifest::Manifest) -> Result<()> {
    write_atomic(
        &sibling(output, ".manifest.json"),
        serde_json::to_string_pretty(&man.to_json())?.as_bytes(),
    )
}

/// Refuses to overwrite finished work unless asked to: a refused command
/// line (`session::Refused`, exit 2), not a failed run.
pub fn check_writable(path: &Path, force: bool) -> Result<()> {
    if path.exists() && !force {
        return Err(crate::session::Refused(format!(
            "{} exists; pass --force to overwrite it",
            path.display()
        ))
        .into());
    }
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    Ok(())
}

/// Writes through a temporary file renamed into place, so a crash never
/// leaves a half-written result under the final name.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = sibling(
        path,
        &format!(
            ".{}.tmp",
            path.extension()
                .map(|e| e.to_string_lossy().to_string())
                .unwrap_or_default()
        ),
    );
    std::fs::write(&tmp, bytes).with_context(|| format!("cannot write {}", tmp.display()))?;
    std::fs::rename(&tmp, path)
        .with_context(|| format!("cannot move {} to {}", tmp.display(), path.display()))?;
    Ok(())
}
