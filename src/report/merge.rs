//! `gearlube-gpu merge`: shard outputs joined into the files one run writes:
//! the rows CSV and, where the shards have them, a sweep's `_jumps.csv` and
//! the `_poincare.csv` section points. Shards hold whole operating points (a
//! sweep's up and down lanes, a census's starts), so every one of these
//! files is the concatenation of the shards' in shard order.
//!
//! Shards that do not make one run (another config or command, a shard
//! missing or given twice, a file shorter than its manifest says) are
//! refused with exit status 2, naming the file, before anything is written.

use super::manifest::Manifest;
use crate::session::Failure;
use serde_json::Value;
use std::path::{Path, PathBuf};

fn bad(msg: String) -> Failure {
    Failure::Input(msg)
}

/// A shard: its index, its CSV, where it sits in the run, and its
/// manifest (typed for grid and sweep; a branches run's as it is).
struct Shard {
    index: usize,
    path: PathBuf,
    of: super::manifest::Shard,
    command: String,
    config_hash: Option<String>,
    parquet: bool,
    raw: Value,
    man: Option<Manifest>,
}

impl Shard {
    fn man(&self) -> &Manifest {
        self.man.as_ref().expect("a grid or sweep shard")
    }
}

fn read_shard(p: &Path) -> Result<Shard, Failure> {
    let mpath = super::sibling(p, ".manifest.json");
    let text = std::fs::read_to_string(&mpath).map_err(|e| {
        bad(format!(
            "{}: no manifest beside it ({}): {e}; was it written by `--shard`?",
            p.display(),
            mpath.display()
        ))
    })?;
    let raw: Value = serde_json::from_str(&text)
        .map_err(|e| bad(format!("{}: unreadable manifest: {e}", mpath.display())))?;
    let unreadable =
        |e: serde_json::Error| bad(format!("{}: unreadable manifest: {e}", mpath.display()));
    let not_shard = || {
        bad(format!(
            "{} was not written by a `--shard I/N` run",
            p.display()
        ))
    };
    if raw["shard"]["index"].as_u64().is_none() {
        return Err(not_shard());
    }
    let of: super::manifest::Shard =
        serde_json::from_value(raw["shard"].clone()).map_err(unreadable)?;
    let command = raw["command"].as_str().unwrap_or_default().to_string();
    let man: Option<Manifest> = if command == "branches" {
        None
    } else {
        let m: Manifest = serde_json::from_value(raw.clone()).map_err(unreadable)?;
        if m.shard().is_none() {
            return Err(not_shard());
        }
        Some(m)
    };
    Ok(Shard {
        index: of.index as usize,
        path: p.to_path_buf(),
        of,
        config_hash: raw["config_hash"].as_str().map(str::to_string),
        parquet: man
            .as_ref()
            .is_some_and(|m| m.format == Some(super::stream::Format::Parquet)),
        command,
        raw,
        man,
    })
}

/// The shards as one complete set, in shard order.
fn complete_set(shards: &[PathBuf], output: &Path) -> Result<Vec<Shard>, Failure> {
    let mut parts = shards
        .iter()
        .map(|p| read_shard(p))
        .collect::<Result<Vec<_>, _>>()?;
    if let Some(p) = parts.iter().find(|s| same_file(&s.path, output)) {
        return Err(bad(format!(
            "{} is both a shard and the output",
            p.path.display()
        )));
    }
    if let Some(s) = parts.iter().find(|s| s.parquet) {
        return Err(bad(format!(
            "{} is a Parquet shard: merge joins CSV shards; Parquet shards are one dataset as they are (pyarrow.dataset, polars.scan_parquet over the files)",
            s.path.display()
        )));
    }
    parts.sort_by_key(|s| s.index);
    let first = &parts[0];
    let n = first.of.count as usize;
    // as JSON values in the messages ("grid", null), as they always read
    let shown = |s: &Shard| {
        (
            serde_json::json!(s.command),
            serde_json::json!(s.config_hash),
        )
    };
    for s in &parts {
        if s.config_hash != first.config_hash || s.command != first.command {
            let ((c, h), (c0, h0)) = (shown(s), shown(first));
            return Err(bad(format!(
                "{} comes from a different config or command ({c} {h}) than {} ({c0} {h0})",
                s.path.display(),
                first.path.display(),
            )));
        }
        if s.of.count != n as u64 {
            return Err(bad(format!(
                "{} is shard {} of {}, {} is one of {n}",
                s.path.display(),
                s.index,
                s.of.count,
                first.path.display()
            )));
        }
    }
    if let Some(w) = parts.windows(2).find(|w| w[0].index == w[1].index) {
        return Err(bad(format!(
            "{} and {} are both shard {} of {n}",
            w[0].path.display(),
            w[1].path.display(),
            w[0].index
        )));
    }
    let missing: Vec<String> = (1..=n)
        .filter(|i| !parts.iter().any(|s| s.index == *i))
        .map(|i| i.to_string())
        .collect();
    if !missing.is_empty() {
        return Err(bad(format!(
            "shard {} of {n} missing: given {}",
            missing.join(", "),
            parts
                .iter()
                .map(|s| format!("{} ({})", s.path.display(), s.index))
                .collect::<Vec<_>>()
                .join(", ")
        )));
    }
    Ok(parts)
}

fn same_file(a: &Path, b: &Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(x), Ok(y)) => x == y,
        _ => a == b,
    }
}

/// Header and body lines of one shard's file.
fn split(path: &Path) -> Result<(String, Vec<String>), Failure> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| bad(format!("cannot read {}: {e}", path.display())))?;
    let mut lines = text.split_inclusive('\n').map(str::to_string);
    let head = lines.next().unwrap_or_default();
    Ok((head, lines.collect()))
}

/// The shards' files of one kind (`suffix` "" for the rows) joined; `rows`
/// gives the rows each body must hold, by its manifest.
fn join(
    parts: &[Shard],
    suffix: &str,
    rows: Option<&dyn Fn(&Shard) -> u64>,
) -> Result<Vec<u8>, Failure> {
    let mut out: Vec<u8> = vec![];
    let mut header: Option<String> = None;
    for s in parts {
        let path = if suffix.is_empty() {
            s.path.clone()
        } else {
            super::sibling(&s.path, suffix)
        };
        let (h, body) = split(&path)?;
        match &header {
            None => {
                out.extend_from_slice(h.as_bytes());
                header = Some(h);
            }
            Some(h0) if *h0 != h => {
                return Err(bad(format!(
                    "{} has other columns than shard {}'s",
                    path.display(),
                    parts[0].index
                )));
            }
            _ => {}
        }
        if let Some(rows) = rows {
            let want = rows(s);
            if body.len() as u64 != want {
                return Err(bad(format!(
                    "{} is incomplete: {} rows, its manifest says {want}",
                    path.display(),
                    body.len()
                )));
            }
        }
        for l in body {
            out.extend_from_slice(l.as_bytes());
        }
    }
    Ok(out)
}

pub fn run(shards: &[PathBuf], output: &Path, force: bool) -> Result<(), Failure> {
    if shards.is_empty() {
        return Err(bad("merge needs the shard CSVs".into()));
    }
    let parts = complete_set(shards, output)?;
    let n = parts.len();
    let lanes: u64 = parts.iter().map(|s| s.of.lanes).sum();
    let total = parts[0].of.total_lanes;
    if lanes != total {
        return Err(bad(format!(
            "the shards hold {lanes} lanes, the run has {total}"
        )));
    }
    // the companion files: a sweep always has its jumps; section points
    // when the shards were run with --poincare (all or none of them)
    if parts[0].command == "branches" {
        return branches(&parts, output, force);
    }
    let mut kinds: Vec<&str> = vec![""];
    if parts[0].command == "sweep" {
        kinds.push("_jumps.csv");
    }
    let has = |s: &Shard, k: &str| super::sibling(&s.path, k).exists();
    if parts.iter().any(|s| has(s, "_poincare.csv")) {
        if let Some(s) = parts.iter().find(|s| !has(s, "_poincare.csv")) {
            return Err(bad(format!(
                "{} has no {} beside it, other shards have section points",
                s.path.display(),
                super::sibling(&s.path, "_poincare.csv").display()
            )));
        }
        kinds.push("_poincare.csv");
    }
    let mut joined = vec![];
    for k in &kinds {
        let target = if k.is_empty() {
            output.to_path_buf()
        } else {
            super::sibling(output, k)
        };
        super::check_writable(&target, force)?;
        let rows: &dyn Fn(&Shard) -> u64 = &|s| s.man().rows;
        joined.push((target, join(&parts, k, k.is_empty().then_some(rows))?));
    }
    for (target, bytes) in &joined {
        super::write_atomic(target, bytes)?;
    }
    let mut man = parts[0].man().clone();
    man.shard = Some(None);
    man.rest.insert(
        "merged_from".into(),
        Value::Array(
            parts
                .iter()
                .map(|s| Value::String(s.path.display().to_string()))
                .collect(),
        ),
    );
    man.output = output.display().to_string();
    man.rows = parts.iter().map(|s| s.man().rows).sum();
    man.instances = total;
    man.capped_steps = parts.iter().map(|s| s.man().capped_steps).sum();
    man.zero_time_legs = parts.iter().map(|s| s.man().zero_time_legs).sum();
    man.wall_time_s = parts.iter().map(|s| s.man().wall_time_s).sum();
    super::write_manifest(output, &man)?;
    eprintln!(
        "merged {n} shards, {total} lanes -> {}",
        joined
            .iter()
            .map(|(p, _)| p.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    );
    Ok(())
}

/// A branches run's shards joined: its three tables (each shard holds
/// whole families, numbered in themselves, so each table is the shards'
/// in shard order: the single run's), and its manifest with the counts
/// summed. The figures are not drawn again here: they need the branches,
/// not their rows.
fn branches(parts: &[Shard], output: &Path, force: bool) -> Result<(), Failure> {
    let count = |k: &'static str| move |s: &Shard| s.raw[k].as_u64().unwrap_or(u64::MAX);
    let kinds: [(&str, &'static str); 3] = [
        ("", "points"),
        ("_events.csv", "events"),
        ("_overlap.csv", "overlap_intervals"),
    ];
    let mut joined = vec![];
    for (k, what) in kinds {
        let target = if k.is_empty() {
            output.to_path_buf()
        } else {
            super::sibling(output, k)
        };
        super::check_writable(&target, force)?;
        let rows = count(what);
        joined.push((target, join(parts, k, Some(&rows))?));
    }
    for (target, bytes) in &joined {
        super::write_atomic(target, bytes)?;
    }
    let mut man = parts[0].raw.clone();
    let sum = |k: &str| -> Value {
        let f: f64 = parts.iter().filter_map(|s| s.raw[k].as_f64()).sum();
        if k == "wall_time_s" {
            Value::from(f)
        } else {
            Value::from(f as u64)
        }
    };
    for k in [
        "points",
        "events",
        "overlap_intervals",
        "branches",
        "families",
        "resumed_families",
        "rounds",
        "map_evaluations",
        "wall_time_s",
    ] {
        man[k] = sum(k);
    }
    let listed = |k: &str| -> Value {
        Value::Array(
            parts
                .iter()
                .flat_map(|s| s.raw[k].as_array().cloned().unwrap_or_default())
                .collect(),
        )
    };
    man["warnings"] = listed("warnings");
    man["no_periodic_start"] = listed("no_periodic_start");
    man["shard"] = Value::Null;
    man["merged_from"] = Value::Array(
        parts
            .iter()
            .map(|s| Value::String(s.path.display().to_string()))
            .collect(),
    );
    super::write_atomic(
        &super::sibling(output, ".manifest.json"),
        serde_json::to_string_pretty(&man)
            .map_err(|e| Failure::Run(e.into()))?
            .as_bytes(),
    )?;
    eprintln!(
        "merged {} shards, {} families -> {}",
        parts.len(),
        parts[0].of.total_lanes,
        joined
            .iter()
            .map(|(p, _)| p.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    );
    Ok(())
}
