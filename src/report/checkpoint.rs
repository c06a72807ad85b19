//! Finished lanes, appended as they complete, so an interrupted run (Ctrl-C,
//! kill, power loss) resumes where it stopped and gives the same CSV.
//!
//! A text file beside the output: a JSON header line naming the format and
//! the run that wrote it (`Identity`: the config by hash, the lane count,
//! the shard, the backend and the precision of the rows), then one line per
//! finished lane with its rows as tokens, reals as the hex bits of their f64
//! so a resumed CSV is byte-identical, and a checksum, so a torn last line
//! (a kill or power loss mid-write) is found and dropped. Plain tokens, not
//! JSON: a million-lane grid appends a million lines. It is only ever
//! replaced by renaming a new file over it, never truncated.
//!
//! A row's tokens are its fields (`Field`) in `FIELDS` order, written and
//! read field by field. Every column of the result table
//! (`report::columns`) names the fields its value is read from
//! (`kept_in`, an exhaustive match: a column with a new source does not
//! compile until it names them), and a test reads every column back from
//! a line, so a column cannot be added and forgotten here.

use super::columns::Source;
use crate::engine::{Diag, OrbitCells, Row, Status};
use crate::solver::Metrics;
use anyhow::{Context, Result};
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

/// What a line keeps of a row, in the order it writes them: every value a
/// column of the run's table reads (`kept_in`) and what the section CSV,
/// the census and the resumed run need besides (the kernel's status, the
/// section points, the orbit's convergence and period).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Field {
    /// the 12 reals (`Metrics::reals`)
    Metrics,
    Status,
    DivergedSample,
    /// the kernel's status word
    KernelStatus,
    Period,
    Spread,
    /// the amplitudes, count first
    Amps,
    /// the exponent, `-` for none
    Lyapunov,
    /// the section points, count first
    Sections,
    /// the plug-in observers' columns, `x` and count first, only where some
    /// run (a row never starts with `x`, so a reader tells them apart)
    Plugins,
    /// the refined orbit, `o` first, only where there is one
    Orbit,
}

/// A line's fields, in order.
pub const FIELDS: [Field; 11] = [
    Field::Metrics,
    Field::Status,
    Field::DivergedSample,
    Field::KernelStatus,
    Field::Period,
    Field::Spread,
    Field::Amps,
    Field::Lyapunov,
    Field::Sections,
    Field::Plugins,
    Field::Orbit,
];

/// The fields a column's value is read from (`columns::cell`): every
/// column of `report::columns` names its own here (a new source does not
/// compile without), so a resumed run writes each column as the run that
/// was not stopped does; the axes are the lane's, not the row's.
pub fn kept_in(s: Source) -> &'static [Field] {
    match s {
        Source::Model
        | Source::Speed
        | Source::Viscosity
        | Source::FilmWidth
        | Source::Param(_)
        | Source::Direction => &[],
        Source::Metric(_) => &[Field::Metrics, Field::Status],
        Source::Period => &[Field::Period, Field::Status],
        Source::Spread => &[Field::Spread, Field::Status],
        Source::Lyapunov => &[Field::Lyapunov, Field::Status],
        Source::Motion => &[Field::Period, Field::Lyapunov, Field::Orbit, Field::Status],
        Source::Amp(_) => &[Field::Amps, Field::Status],
        Source::Plugin(_) => &[Field::Plugins, Field::Status],
        Source::Orbit(_) => &[Field::Orbit, Field::Status],
        Source::Status => &[Field::Status],
        Source::DivergedSample => &[Field::DivergedSample, Field::Status],
    }
}

/// One field of a row as space-separated tokens.
fn put_field(out: &mut Vec<u8>, f: Field, r: &Row) {
    let d = &r.diag;
    match f {
        Field::Metrics => r.m.reals().into_iter().for_each(|x| put_hex(out, x)),
        Field::Status => put_int(out, status_code(r.status)),
        Field::DivergedSample => put_int(out, r.m.diverged_sample as u64),
        Field::KernelStatus => put_int(out, r.m.status as u64),
        Field::Period => put_int(out, d.period as u64),
        Field::Spread => put_hex(out, d.spread),
        Field::Amps => put_reals(out, &d.amps),
        Field::Lyapunov => match d.lyapunov {
            Some(l) => put_hex(out, l),
            None => out.extend_from_slice(b"- "),
        },
        Field::Sections => {
            put_int(out, d.sections.len() as u64);
            d.sections.iter().flatten().for_each(|x| put_hex(out, *x));
        }
        Field::Plugins if d.extra.is_empty() => {}
        Field::Plugins => {
            out.extend_from_slice(b"x ");
            put_reals(out, &d.extra);
        }
        Field::Orbit => {
            let Some(o) = &d.orbit else { return };
            out.extend_from_slice(b"o ");
            for x in [o.dte, o.rate, o.residual] {
                put_hex(out, x);
            }
            put_int(out, o.iterations as u64);
            put_int(out, o.converged as u64);
            o.multipliers
                .iter()
                .flatten()
                .for_each(|m| put_hex(out, *m));
            put_hex(out, o.floquet);
            put_int(out, o.period as u64);
        }
    }
}

/// A count, then the reals.
fn put_reals(out: &mut Vec<u8>, x: &[f64]) {
    put_int(out, x.len() as u64);
    x.iter().for_each(|a| put_hex(out, *a));
}

/// One row as its fields' tokens (`FIELDS`).
fn put_row(out: &mut Vec<u8>, r: &Row) {
    for f in FIELDS {
        put_field(out, f, r);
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
    /// A count, then that many reals.
    fn reals(&mut self) -> Option<Vec<f64>> {
        let n = self.int()? as usize;
        (0..n).map(|_| self.real()).collect()
    }
    /// Whether the next token is `mark`, taking it if so.
    fn marked(&mut self, mark: &str) -> bool {
        let m = self.0.clone().next() == Some(mark);
        if m {
            self.0.next();
        }
        m
    }
}

/// A row as its line's fields fill it.
#[derive(Default)]
struct Parts {
    reals: [f64; 12],
    status: u64,
    diverged: u32,
    kernel: u32,
    diag: Diag,
}

/// One field of a row, read as `put_field` wrote it.
fn field_from(t: &mut Tokens, f: Field, p: &mut Parts) -> Option<()> {
    let d = &mut p.diag;
    match f {
        Field::Metrics => {
            for v in &mut p.reals {
                *v = t.real()?;
            }
        }
        Field::Status => p.status = t.int()?,
        Field::DivergedSample => p.diverged = t.int()? as u32,
        Field::KernelStatus => p.kernel = t.int()? as u32,
        Field::Period => d.period = t.int()? as u32,
        Field::Spread => d.spread = t.real()?,
        Field::Amps => d.amps = t.reals()?,
        Field::Lyapunov if t.marked("-") => d.lyapunov = None,
        Field::Lyapunov => d.lyapunov = Some(t.real()?),
        Field::Sections => {
            let n = t.int()? as usize;
            d.sections = (0..n)
                .map(|_| Some([t.real()?, t.real()?]))
                .collect::<Option<Vec<_>>>()?;
        }
        Field::Plugins if t.marked("x") => d.extra = t.reals()?,
        Field::Plugins => d.extra = vec![],
        Field::Orbit if t.marked("o") => {
            let (dte, rate, residual) = (t.real()?, t.real()?, t.real()?);
            let (iterations, converged) = (t.int()? as u32, t.int()? != 0);
            let mut multipliers = [[0.0; 2]; 2];
            for m in multipliers.iter_mut().flatten() {
                *m = t.real()?;
            }
            d.orbit = Some(OrbitCells {
                dte,
                rate,
                residual,
                iterations,
                converged,
                multipliers,
                floquet: t.real()?,
                period: t.int()? as u32,
            });
        }
        Field::Orbit => d.orbit = None,
    }
    Some(())
}

fn row_from(t: &mut Tokens) -> Option<Row> {
    let mut p = Parts::default();
    for f in FIELDS {
        field_from(t, f, &mut p)?;
    }
    Some(Row {
        m: Metrics::from_reals(p.reals, p.kernel, p.diverged),
        status: match p.status {
            0 => Status::Ok,
            1 => Status::Diverged,
            _ => Status::Skipped,
        },
        diag: p.diag,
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

/// 3: the header names the shard, the backend and the precision (a format
/// 2 checkpoint cannot say which shard it holds, so it is not resumed)
const VERSION: u64 = 3;

/// The run a checkpoint's lanes belong to. Lane i of a checkpoint is lane
/// i of its shard, computed on its backend in its precision: resumed by
/// another shard, its rows would be written under other operating points'
/// parameters; by another backend or precision, the file would mix rows
/// of two computations.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Identity {
    /// the config and command (`job::config_hash`)
    pub config_hash: u64,
    /// the shard's lanes
    pub lanes: usize,
    /// `--shard I/N`
    pub shard: Option<(usize, usize)>,
    /// "gpu" or "cpu", as the run resolved it (`--backend auto` included)
    pub backend: &'static str,
    /// what the rows were computed in: "f32" (the GPU in f32) or "f64"
    pub precision: &'static str,
}

impl Identity {
    pub fn header(&self) -> Value {
        json!({
            "gearlube_checkpoint": VERSION,
            "config_hash": format!("{:016x}", self.config_hash),
            "lanes": self.lanes,
            "shard": self.shard.map(|(i, n)| format!("{i}/{n}")),
            "backend": self.backend,
            "precision": self.precision,
        })
    }
}

fn shard_text(s: &Value) -> String {
    match s.as_str() {
        Some(s) => format!("--shard {s}"),
        None => "without --shard".into(),
    }
}

/// A `--resume` that does not fit the checkpoint: a command line refused
/// before anything runs (exit 2), the checkpoint left as it is.
fn refuse(path: &Path, what: &[String]) -> anyhow::Error {
    crate::session::Refused(format!(
        "{} {}; resume it with the command line that wrote it, or rerun without --resume (and with --force) to start over",
        path.display(),
        what.join("; it ")
    ))
    .into()
}

/// Every way the checkpoint's header differs from `id`, named as the
/// command line names it (all of them: a user who fixes one learns of the
/// others now, not on the next try).
fn mismatch(head: &Value, id: &Identity, path: &Path) -> Option<anyhow::Error> {
    let want = id.header();
    if head["gearlube_checkpoint"] != want["gearlube_checkpoint"] {
        // the other fields mean nothing in another format
        return Some(refuse(
            path,
            &[format!(
                "was written by another version of gearlube-gpu (checkpoint format {}, this one reads {VERSION})",
                head["gearlube_checkpoint"]
            )],
        ));
    }
    let mut what = vec![];
    if head["shard"] != want["shard"] {
        what.push(format!(
            "was written by {}, this run is {}",
            shard_text(&head["shard"]),
            shard_text(&want["shard"])
        ));
    }
    if head["backend"] != want["backend"] {
        what.push(format!(
            "was written on the {} backend, this run is on the {} backend (--backend)",
            head["backend"].as_str().unwrap_or("?"),
            id.backend
        ));
    }
    if head["precision"] != want["precision"] {
        what.push(format!(
            "was written in {}, this run computes in {} ([simulation] precision)",
            head["precision"].as_str().unwrap_or("?"),
            id.precision
        ));
    }
    if head["config_hash"] != want["config_hash"] || head["lanes"] != want["lanes"] {
        what.push("was written by a different config or command".into());
    }
    (!what.is_empty()).then(|| refuse(path, &what))
}

/// The checkpoint beside `output` as text, its header checked against
/// `id`: one of another run is refused (`session::Refused`, naming what
/// differs). Its lines after the first are the caller's to read.
pub fn read_body(output: &Path, id: &Identity) -> Result<String> {
    let path = path_for(output);
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("--resume: cannot read the checkpoint {}", path.display()))?;
    let head: Value = text
        .lines()
        .next()
        .and_then(|l| serde_json::from_str(l).ok())
        .unwrap_or(Value::Null);
    match mismatch(&head, id, &path) {
        Some(e) => Err(e),
        None => Ok(text),
    }
}

impl Checkpoint {
    /// Starts a new checkpoint in place of any old one: written beside it
    /// and renamed over it once its header is on disk, so that the old one
    /// is whole until the new one is.
    pub fn create(output: &Path, id: &Identity) -> Result<Self> {
        Self::replace(output, id, &HashMap::new())
    }

    /// A checkpoint of `id` holding `done`, written to a temporary file and
    /// renamed over the old one once durable: a kill or power loss before
    /// the rename leaves the old file whole, after it the new one; never
    /// a truncated one. The file stays open to append to.
    fn replace(output: &Path, id: &Identity, done: &HashMap<usize, Vec<Row>>) -> Result<Self> {
        let path = path_for(output);
        let tmp = super::sibling(output, ".checkpoint.tmp");
        let file = std::fs::File::create(&tmp)
            .with_context(|| format!("cannot create {}", tmp.display()))?;
        let mut ck = Checkpoint {
            path: path.clone(),
            file: std::io::BufWriter::with_capacity(1 << 20, file),
            line: Vec::with_capacity(4096),
            flushed: std::time::Instant::now(),
        };
        writeln!(ck.file, "{}", id.header())?;
        let mut keys: Vec<_> = done.keys().copied().collect();
        keys.sort();
        for i in keys {
            ck.append(i, &done[&i])?;
        }
        ck.sync()?;
        std::fs::rename(&tmp, &path)
            .with_context(|| format!("cannot move {} to {}", tmp.display(), path.display()))?;
        // the rename itself made durable: the directory's entry
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::File::open(dir).and_then(|d| d.sync_all()).ok();
        }
        Ok(ck)
    }

    /// Reads a checkpoint of the run `id` and reopens it for appending; one
    /// of another run is refused (`session::Refused`, naming what differs).
    pub fn resume(output: &Path, id: &Identity) -> Result<(Self, HashMap<usize, Vec<Row>>)> {
        let text = read_body(output, id)?;
        let mut done = HashMap::new();
        for l in text.lines().skip(1) {
            let Some((i, rows)) = parse_line(l) else {
                break;
            };
            done.insert(i, rows);
        }
        // rewritten without a torn tail, then appended to
        let ck = Checkpoint::replace(output, id, &done)?;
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::columns::{cell, columns};

    /// Rows with every field a line keeps: ok with a converged orbit and
    /// the plug-ins' columns, ok with an orbit that did not converge and
    /// no exponent, a diverged row, a skipped one.
    fn rows() -> Vec<Row> {
        let reals = |k: f64| std::array::from_fn(|i| k + i as f64 / 7.0);
        let orbit = OrbitCells {
            dte: 1.5e-5,
            rate: -2.25e-3,
            residual: 3e-13,
            iterations: 4,
            converged: true,
            multipliers: [[0.5, -0.25], [0.125, 0.0625]],
            floquet: -12.5,
            period: 2,
        };
        let diag = Diag {
            period: 2,
            spread: 1.25e-7,
            amps: vec![1e-6, 2e-7],
            lyapunov: Some(-3.5),
            sections: vec![[1e-6, 2e-3], [-1e-6, 3e-3]],
            extra: vec![0.75],
            orbit: Some(orbit),
        };
        let row = |k: f64, status, kernel, diverged, diag| Row {
            m: Metrics::from_reals(reals(k), kernel, diverged),
            status,
            diag,
        };
        vec![
            row(1.0, Status::Ok, 0, 0, diag.clone()),
            row(
                2.0,
                Status::Ok,
                0,
                0,
                Diag {
                    period: 0,
                    lyapunov: None,
                    extra: vec![],
                    orbit: Some(OrbitCells {
                        converged: false,
                        ..orbit
                    }),
                    ..diag
                },
            ),
            row(f64::NAN, Status::Diverged, 3, 1234, Diag::default()),
            row(0.0, Status::Skipped, 0, 0, Diag::default()),
        ]
    }

    fn line(rows: &[Row]) -> String {
        let mut out = vec![];
        lane_line(&mut out, 7, rows);
        String::from_utf8(out).unwrap()
    }

    /// The line of these rows, as checkpoint format 3 writes it: a file
    /// written before resumes.
    #[test]
    fn a_line_is_format_3() {
        let l = line(&rows());
        assert_eq!(l, GOLDEN, "{l}");
    }

    const GOLDEN: &str = concat!(
        "7 4 80785995ad6ef900 3ff0000000000000 3ff2492492492492 ",
        "3ff4924924924924 3ff6db6db6db6db7 3ff9249249249249 3ffb6db6db6db6dc ",
        "3ffdb6db6db6db6e 4000000000000000 4001249249249249 4002492492492492 ",
        "40036db6db6db6dc 4004924924924924 0 0 0 2 3e80c6f7a0b5ed8d 2 ",
        "3eb0c6f7a0b5ed8d 3e8ad7f29abcaf48 c00c000000000000 2 ",
        "3eb0c6f7a0b5ed8d 3f60624dd2f1a9fc beb0c6f7a0b5ed8d 3f689374bc6a7efa ",
        "x 1 3fe8000000000000 o 3eef75104d551d69 bf626e978d4fdf3b ",
        "3d551c51ce3718e1 4 1 3fe0000000000000 bfd0000000000000 ",
        "3fc0000000000000 3fb0000000000000 c029000000000000 2 ",
        "4000000000000000 4001249249249249 4002492492492492 40036db6db6db6db ",
        "4004924924924924 4005b6db6db6db6e 4006db6db6db6db7 4008000000000000 ",
        "4009249249249249 400a492492492492 400b6db6db6db6dc 400c924924924924 ",
        "0 0 0 0 3e80c6f7a0b5ed8d 2 3eb0c6f7a0b5ed8d 3e8ad7f29abcaf48 - 2 ",
        "3eb0c6f7a0b5ed8d 3f60624dd2f1a9fc beb0c6f7a0b5ed8d 3f689374bc6a7efa ",
        "o 3eef75104d551d69 bf626e978d4fdf3b 3d551c51ce3718e1 4 0 ",
        "3fe0000000000000 bfd0000000000000 3fc0000000000000 3fb0000000000000 ",
        "c029000000000000 2 7ff8000000000000 7ff8000000000000 ",
        "7ff8000000000000 7ff8000000000000 7ff8000000000000 7ff8000000000000 ",
        "7ff8000000000000 7ff8000000000000 7ff8000000000000 7ff8000000000000 ",
        "7ff8000000000000 7ff8000000000000 1 1234 3 0 0000000000000000 0 - 0 ",
        "0000000000000000 3fc2492492492492 3fd2492492492492 3fdb6db6db6db6db ",
        "3fe2492492492492 3fe6db6db6db6db7 3feb6db6db6db6db 3ff0000000000000 ",
        "3ff2492492492492 3ff4924924924925 3ff6db6db6db6db7 3ff9249249249249 ",
        "2 0 0 0 0000000000000000 0 - 0 \n",
    );

    /// Every column of a run with every diagnostic says the same of a row
    /// read back from its line as of the row: the checkpoint keeps what
    /// the column list reads (`kept_in`).
    #[test]
    fn every_column_survives_a_checkpoint() {
        let diag = crate::observe::Diagnostics {
            poincare_points: 8,
            harmonics: vec![1.0, 0.5],
            lyapunov: true,
            observers: crate::observe::plugins::names()
                .into_iter()
                .map(String::from)
                .collect(),
            orbits: true,
            ..Default::default()
        };
        let cfg = crate::config::parse_str(
            "model = \"MWF\"\n[grid]\nspeed_rpm = [1500.0]\n",
            "checkpoint.toml",
        )
        .unwrap();
        let lane = &crate::schedule::grid_lanes(&cfg).unwrap()[0];
        let rows = rows();
        let l = line(&rows);
        let (i, back) = parse_line(l.trim_end_matches('\n')).expect("a whole line");
        assert_eq!((i, back.len()), (7, rows.len()));
        let cols = columns(&[], true, &diag);
        for c in &cols {
            assert!(kept_in(c.source).iter().all(|f| FIELDS.contains(f)));
            for (a, b) in rows.iter().zip(&back) {
                let (x, y) = (cell(c.source, lane, 0, a), cell(c.source, lane, 0, b));
                assert_eq!(format!("{x:?}"), format!("{y:?}"), "{}", c.name);
            }
        }
        assert_eq!(format!("{rows:?}"), format!("{back:?}"));
    }
}
