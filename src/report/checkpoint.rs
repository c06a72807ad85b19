//! Finished lanes, appended as they complete, so an interrupted run (Ctrl-C,
//! kill, power loss) resumes where it stopped and gives the same CSV.
//!
//! A text file beside the output: a JSON header line naming the format, the
//! config (by hash) and the lane count, then one line per finished lane with
//! its rows as tokens, reals as the hex bits of their f64 so a resumed CSV is
//! byte-identical, and a checksum, so a torn last line (a kill or power loss
//! mid-write) is found and dropped. Plain tokens, not JSON: a million-lane
//! grid appends a million lines.

use crate::engine::{Diag, OrbitCells, Row, Status};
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

const HEX: &[u8; 16] = b"0123456789abcdef";

/// 64 bits as 16 hex digits, then a space.
fn put_bits(out: &mut Vec<u8>, b: u64) {
    for i in (0..16).rev() {
        out.push(HEX[((b >> (4 * i)) & 15) as usize]);
    }
    out.push(b' ');
}

/// The bits of an f64 as 16 hex digits, then a space.
fn put_hex(out: &mut Vec<u8>, x: f64) {
    put_bits(out, x.to_bits());
}

fn put_int(out: &mut Vec<u8>, x: u64) {
    super::fastnum::put_u64(out, x);
    out.push(b' ');
}

/// One row as space-separated tokens: the 12 reals, status, diverged
/// sample, kernel status, period, spread, the amplitudes (count first), the
/// exponent (`-` for none), the section points (count first), the plug-in
/// observers' columns (`x` and count first, only where some run), the
/// refined orbit (`o` first, only where there is one).
fn put_row(out: &mut Vec<u8>, r: &Row) {
    for x in r.m.reals() {
        put_hex(out, x);
    }
    put_int(out, status_code(r.status));
    put_int(out, r.m.diverged_sample as u64);
    put_int(out, r.m.status as u64);
    let d = &r.diag;
    put_int(out, d.period as u64);
    put_hex(out, d.spread);
    put_int(out, d.amps.len() as u64);
    for a in &d.amps {
        put_hex(out, *a);
    }
    match d.lyapunov {
        Some(l) => put_hex(out, l),
        None => out.extend_from_slice(b"- "),
    }
    put_int(out, d.sections.len() as u64);
    for p in &d.sections {
        put_hex(out, p[0]);
        put_hex(out, p[1]);
    }
    // the plug-ins' columns, only where some run: `x`, the count, the
    // values (a row never starts with `x`, so a reader tells them apart)
    if !d.extra.is_empty() {
        out.extend_from_slice(b"x ");
        put_int(out, d.extra.len() as u64);
        for a in &d.extra {
            put_hex(out, *a);
        }
    }
    // the refined orbit, only where there is one: `o` and its cells
    if let Some(o) = &d.orbit {
        out.extend_from_slice(b"o ");
        for x in [o.dte, o.rate, o.residual] {
            put_hex(out, x);
        }
        put_int(out, o.iterations as u64);
        put_int(out, o.converged as u64);
        for m in o.multipliers.iter().flatten() {
            put_hex(out, *m);
        }
        put_hex(out, o.floquet);
        put_int(out, o.period as u64);
    }
}

struct Tokens<'a>(std::str::SplitAsciiWhitespace<'a>);

impl Tokens<'_> {
    fn int(&mut self) -> Option<u64> {
        self.0.next()?.parse().ok()
    }
    fn real(&mut self) -> Option<f64> {
        Some(f64::from_bits(
            u64::from_str_radix(self.0.next()?, 16).ok()?,
        ))
    }
}

fn row_from(t: &mut Tokens) -> Option<Row> {
    let mut x = [0f64; 12];
    for v in &mut x {
        *v = t.real()?;
    }
    let status = match t.int()? {
        0 => Status::Ok,
        1 => Status::Diverged,
        _ => Status::Skipped,
    };
    let diverged = t.int()? as u32;
    let kstatus = t.int()? as u32;
    let period = t.int()? as u32;
    let spread = t.real()?;
    let na = t.int()? as usize;
    let amps = (0..na).map(|_| t.real()).collect::<Option<Vec<_>>>()?;
    let lyapunov = match t.0.clone().next()? {
        "-" => {
            t.0.next();
            None
        }
        _ => Some(t.real()?),
    };
    let ns = t.int()? as usize;
    let sections = (0..ns)
        .map(|_| Some([t.real()?, t.real()?]))
        .collect::<Option<Vec<_>>>()?;
    let extra = if t.0.clone().next() == Some("x") {
        t.0.next();
        let n = t.int()? as usize;
        (0..n).map(|_| t.real()).collect::<Option<Vec<_>>>()?
    } else {
        vec![]
    };
    let orbit = if t.0.clone().next() == Some("o") {
        t.0.next();
        let (dte, rate, residual) = (t.real()?, t.real()?, t.real()?);
        let (iterations, converged) = (t.int()? as u32, t.int()? != 0);
        let mut multipliers = [[0.0; 2]; 2];
        for m in multipliers.iter_mut().flatten() {
            *m = t.real()?;
        }
        Some(OrbitCells {
            dte,
            rate,
            residual,
            iterations,
            converged,
            multipliers,
            floquet: t.real()?,
            period: t.int()? as u32,
        })
    } else {
        None
    };
    Some(Row {
        m: Metrics::from_reals(x, kstatus, diverged),
        status,
        diag: Diag {
            period,
            spread,
            amps,
            lyapunov,
            sections,
            extra,
            orbit,
        },
    })
}

/// One finished lane as a line: `<lane> <rows> <fnv1a of the rest, hex>
/// <rows' tokens>`; the checksum finds a line torn by a kill mid-write.
fn lane_line(out: &mut Vec<u8>, lane: usize, rows: &[Row]) {
    let mut body = Vec::with_capacity(400 * rows.len());
    for r in rows {
        put_row(&mut body, r);
    }
    put_int(out, lane as u64);
    put_int(out, rows.len() as u64);
    put_bits(out, fnv1a(&body));
    out.extend_from_slice(&body);
    out.push(b'\n');
}

fn parse_line(l: &str) -> Option<(usize, Vec<Row>)> {
    let mut head = l.splitn(4, ' ');
    let lane: usize = head.next()?.parse().ok()?;
    let n: usize = head.next()?.parse().ok()?;
    let h = u64::from_str_radix(head.next()?, 16).ok()?;
    let body = head.next()?;
    // the body as written, its trailing space included
    if fnv1a(body.as_bytes()) != h {
        return None;
    }
    let mut t = Tokens(body.split_ascii_whitespace());
    let rows = (0..n)
        .map(|_| row_from(&mut t))
        .collect::<Option<Vec<_>>>()?;
    t.0.next().is_none().then_some((lane, rows))
}

pub struct Checkpoint {
    pub path: PathBuf,
    file: std::io::BufWriter<std::fs::File>,
    line: Vec<u8>,
    flushed: std::time::Instant,
}

pub fn path_for(output: &Path) -> PathBuf {
    super::sibling(output, ".checkpoint")
}

/// What a kill may lose: lanes appended since the last flush, at most this
/// long ago (a flush per lane would be a write per lane of a 1M-lane grid).
const FLUSH_EVERY: std::time::Duration = std::time::Duration::from_millis(200);

const VERSION: u64 = 2;

impl Checkpoint {
    /// Starts a new checkpoint (truncating any old one).
    pub fn create(output: &Path, hash: u64, lanes: usize) -> Result<Self> {
        let path = path_for(output);
        let file = std::fs::File::create(&path)
            .with_context(|| format!("cannot create {}", path.display()))?;
        let mut file = std::io::BufWriter::with_capacity(1 << 20, file);
        writeln!(
            file,
            "{}",
            json!({"gearlube_checkpoint": VERSION, "config_hash": format!("{hash:016x}"), "lanes": lanes})
        )?;
        file.flush()?;
        file.get_ref().sync_data()?;
        Ok(Checkpoint {
            path,
            file,
            line: Vec::with_capacity(4096),
            flushed: std::time::Instant::now(),
        })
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
        if head["gearlube_checkpoint"] != json!(VERSION) {
            bail!(
                "{} was written by another version of gearlube-gpu (checkpoint format {}, this one reads {VERSION}); rerun without --resume (and with --force) to start over",
                path.display(),
                head["gearlube_checkpoint"]
            );
        }
        if head["config_hash"] != json!(format!("{hash:016x}")) || head["lanes"] != json!(lanes) {
            bail!(
                "{} was written by a different config or command; rerun without --resume (and with --force) to start over",
                path.display()
            );
        }
        let mut done = HashMap::new();
        for l in lines {
            let Some((i, rows)) = parse_line(l) else {
                break;
            };
            done.insert(i, rows);
        }
        // rewrite without a torn tail, then append
        let mut ck = Checkpoint::create(output, hash, lanes)?;
        let mut keys: Vec<_> = done.keys().copied().collect();
        keys.sort();
        for i in keys {
            ck.append(i, &done[&i])?;
        }
        ck.sync()?;
        Ok((ck, done))
    }

    pub fn append(&mut self, lane: usize, rows: &[Row]) -> Result<()> {
        self.line.clear();
        lane_line(&mut self.line, lane, rows);
        self.file.write_all(&self.line)?;
        if self.flushed.elapsed() >= FLUSH_EVERY {
            self.file.flush()?;
            self.flushed = std::time::Instant::now();
        }
        Ok(())
    }

    /// Makes what was appended durable (once per block, not per lane).
    pub fn sync(&mut self) -> Result<()> {
        self.file.flush()?;
        self.file.get_ref().sync_data()?;
        self.flushed = std::time::Instant::now();
        Ok(())
    }

    pub fn finish(self) -> Result<()> {
        drop(self.file);
        std::fs::remove_file(&self.path).ok();
        Ok(())
    }
}
