//! `gearlube-gpu merge`: shard outputs joined into the file one run writes.

use crate::session::Failure;
use anyhow::{Context, anyhow};
use serde_json::Value;
use std::path::{Path, PathBuf};

fn fail(msg: String) -> Failure {
    Failure::Run(anyhow!(msg))
}

pub fn run(shards: &[PathBuf], output: &Path, force: bool) -> Result<(), Failure> {
    if shards.is_empty() {
        return Err(fail("merge needs the shard CSVs".into()));
    }
    let mut parts: Vec<(usize, PathBuf, Value)> = vec![];
    for p in shards {
        let mpath = super::sibling(p, ".manifest.json");
        let text = std::fs::read_to_string(&mpath).map_err(|e| {
            fail(format!(
                "{}: no manifest beside it ({}): {e}; was it written by `--shard`?",
                p.display(),
                mpath.display()
            ))
        })?;
        let m: Value = serde_json::from_str(&text)
            .map_err(|e| fail(format!("{}: unreadable manifest: {e}", mpath.display())))?;
        let idx = m["shard"]["index"].as_u64().ok_or_else(|| {
            fail(format!(
                "{} was not written by a `--shard I/N` run",
                p.display()
            ))
        })?;
        parts.push((idx as usize, p.clone(), m));
    }
    parts.sort_by_key(|p| p.0);
    let n = parts[0].2["shard"]["count"].as_u64().unwrap_or(0) as usize;
    let hash = parts[0].2["config_hash"].clone();
    for (i, p, m) in &parts {
        if m["config_hash"] != hash || m["command"] != parts[0].2["command"] {
            return Err(fail(format!(
                "{} comes from a different config or command than {}",
                p.display(),
                parts[0].1.display()
            )));
        }
        if m["shard"]["count"].as_u64() != Some(n as u64) {
            return Err(fail(format!(
                "{} is shard {i} of {}, the others of {n}",
                p.display(),
                m["shard"]["count"]
            )));
        }
    }
    let have: Vec<usize> = parts.iter().map(|p| p.0).collect();
    let want: Vec<usize> = (1..=n).collect();
    if have != want {
        let missing: Vec<String> = want
            .iter()
            .filter(|i| !have.contains(i))
            .map(|i| i.to_string())
            .collect();
        let dup = have.windows(2).any(|w| w[0] == w[1]);
        return Err(fail(format!(
            "incomplete set of {n} shards: {}{}",
            if missing.is_empty() {
                String::new()
            } else {
                format!("missing {}", missing.join(", "))
            },
            if dup { " (a shard given twice)" } else { "" }
        )));
    }
    super::check_writable(output, force)?;
    let mut out: Vec<u8> = vec![];
    let mut header: Option<String> = None;
    let mut lanes = 0u64;
    for (i, p, m) in &parts {
        let text =
            std::fs::read_to_string(p).with_context(|| format!("cannot read {}", p.display()))?;
        let mut lines = text.split_inclusive('\n');
        let h = lines.next().unwrap_or("").to_string();
        match &header {
            None => {
                out.extend_from_slice(h.as_bytes());
                header = Some(h);
            }
            Some(h0) if *h0 != h => {
                return Err(fail(format!(
                    "{} has other columns than shard 1",
                    p.display()
                )));
            }
            _ => {}
        }
        let body: Vec<&str> = lines.collect();
        let rows = m["rows"].as_u64().unwrap_or(u64::MAX);
        if body.len() as u64 != rows {
            return Err(fail(format!(
                "shard {i} ({}) is incomplete: {} rows, its manifest says {rows}",
                p.display(),
                body.len()
            )));
        }
        for l in body {
            out.extend_from_slice(l.as_bytes());
        }
        lanes += m["shard"]["lanes"].as_u64().unwrap_or(0);
    }
    let total = parts[0].2["shard"]["total_lanes"].as_u64().unwrap_or(0);
    if lanes != total {
        return Err(fail(format!(
            "the shards hold {lanes} lanes, the run has {total}"
        )));
    }
    super::write_atomic(output, &out)?;
    let mut man = parts[0].2.clone();
    man["shard"] = Value::Null;
    man["merged_from"] = Value::Array(
        parts
            .iter()
            .map(|p| Value::String(p.1.display().to_string()))
            .collect(),
    );
    man["output"] = Value::String(output.display().to_string());
    man["rows"] = serde_json::json!(
        parts
            .iter()
            .map(|p| p.2["rows"].as_u64().unwrap_or(0))
            .sum::<u64>()
    );
    man["instances"] = serde_json::json!(total);
    man["wall_time_s"] = serde_json::json!(
        parts
            .iter()
            .map(|p| p.2["wall_time_s"].as_f64().unwrap_or(0.0))
            .sum::<f64>()
    );
    super::write_manifest(output, &man)?;
    eprintln!("merged {n} shards, {total} lanes -> {}", output.display());
    Ok(())
}
