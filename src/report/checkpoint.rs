//! Finished lanes, appended as they complete, so an interrupted run (Ctrl-C,
//! kill, power loss) resumes where it stopped and gives the same CSV.
//!
//! A text file beside the output: a header line naming the config (by hash)
//! and the lane count, then one line per finished lane with its rows, reals
//! as the bits of their f64 so a resumed CSV is byte-identical. A torn last
//! line (power loss mid-write) is ignored.

use crate::engine::{Diag, Row, Status};
use crate::solver::Metrics;
use anyhow::{Context, Result, bail};
use serde_json::{Value, json};
use std::collections::HashMap;
use std::io::Write;
use std::path::{Path, PathBuf};

/// FNV-1a, 64 bit: stable across runs and builds (std's hasher is not).
pub fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf29ce484222325;
    for b in bytes {
        h ^= *b as u64;
        h = h.wrapping_mul(0x100000001b3);
    }
    h
}

fn status_code(s: Status) -> u64 {
    match s {
        Status::Ok => 0,
        Status::Diverged => 1,
        Status::Skipped => 2,
    }
}

fn hex(x: f64) -> String {
    format!("{:016x}", x.to_bits())
}

fn unhex(v: &Value) -> Option<f64> {
    Some(f64::from_bits(u64::from_str_radix(v.as_str()?, 16).ok()?))
}

fn row_json(r: &Row) -> Value {
    let m = &r.m;
    let bits: Vec<String> = m.reals().iter().map(|x| hex(*x)).collect();
    let d = &r.diag;
    json!({
        "m": bits,
        "s": status_code(r.status),
        "d": m.diverged_sample,
        "k": m.status,
        "p": d.period,
        "sp": hex(d.spread),
        "a": d.amps.iter().map(|x| hex(*x)).collect::<Vec<_>>(),
        "l": d.lyapunov.map(hex),
        "x": d.sections.iter().map(|x| [hex(x[0]), hex(x[1])]).collect::<Vec<_>>(),
    })
}

fn row_from(v: &Value) -> Option<Row> {
    let bits = v["m"].as_array()?;
    let mut x = [0f64; 12];
    for (i, b) in bits.iter().enumerate().take(12) {
        x[i] = unhex(b)?;
    }
    let diag = Diag {
        period: v["p"].as_u64()? as u32,
        spread: unhex(&v["sp"])?,
        amps: v["a"]
            .as_array()?
            .iter()
            .map(unhex)
            .collect::<Option<_>>()?,
        lyapunov: match &v["l"] {
            Value::Null => None,
            x => Some(unhex(x)?),
        },
        sections: v["x"]
            .as_array()?
            .iter()
            .map(|p| Some([unhex(&p[0])?, unhex(&p[1])?]))
            .collect::<Option<_>>()?,
    };
    let status = match v["s"].as_u64()? {
        0 => Status::Ok,
        1 => Status::Diverged,
        _ => Status::Skipped,
    };
    Some(Row {
        m: Metrics::from_reals(x, v["k"].as_u64()? as u32, v["d"].as_u64()? as u32),
        status,
        diag,
    })
}

pub struct Checkpoint {
    pub path: PathBuf,
    file: std::fs::File,
}

pub fn path_for(output: &Path) -> PathBuf {
    super::sibling(output, ".checkpoint")
}

impl Checkpoint {
    /// Starts a new checkpoint (truncating any old one).
    pub fn create(output: &Path, hash: u64, lanes: usize) -> Result<Self> {
        let path = path_for(output);
        let mut file = std::fs::File::create(&path)
            .with_context(|| format!("cannot create {}", path.display()))?;
        writeln!(
            file,
            "{}",
            json!({"gearlube_checkpoint": 1, "config_hash": format!("{hash:016x}"), "lanes": lanes})
        )?;
        file.sync_data()?;
        Ok(Checkpoint { path, file })
    }

    /// Reads a checkpoint and reopens it for appending.
    pub fn resume(
        output: &Path,
        hash: u64,
        lanes: usize,
    ) -> Result<(Self, HashMap<usize, Vec<Row>>)> {
        let path = path_for(output);
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("--resume: cannot read the checkpoint {}", path.display()))?;
        let mut lines = text.lines();
        let head: Value = lines
            .next()
            .and_then(|l| serde_json::from_str(l).ok())
            .unwrap_or(Value::Null);
        if head["config_hash"] != json!(format!("{hash:016x}")) || head["lanes"] != json!(lanes) {
            bail!(
                "{} was written by a different config or command; rerun without --resume (and with --force) to start over",
                path.display()
            );
        }
        let mut done = HashMap::new();
        for l in lines {
            let Ok(v) = serde_json::from_str::<Value>(l) else {
                break;
            };
            let (Some(i), Some(rows)) = (v["lane"].as_u64(), v["rows"].as_array()) else {
                break;
            };
            let rows: Option<Vec<Row>> = rows.iter().map(row_from).collect();
            let Some(rows) = rows else { break };
            done.insert(i as usize, rows);
        }
        // rewrite without a torn tail, then append
        let mut ck = Checkpoint::create(output, hash, lanes)?;
        let mut keys: Vec<_> = done.keys().copied().collect();
        keys.sort();
        for i in keys {
            ck.append(i, &done[&i])?;
        }
        Ok((ck, done))
    }

    pub fn append(&mut self, lane: usize, rows: &[Row]) -> Result<()> {
        let v = json!({"lane": lane, "rows": rows.iter().map(row_json).collect::<Vec<_>>()});
        writeln!(self.file, "{v}")?;
        self.file.flush()?;
        Ok(())
    }

    /// Makes what was appended durable (once per block, not per lane).
    pub fn sync(&mut self) -> Result<()> {
        self.file.sync_data()?;
        Ok(())
    }

    pub fn finish(self) -> Result<()> {
        drop(self.file);
        std::fs::remove_file(&self.path).ok();
        Ok(())
    }
}
