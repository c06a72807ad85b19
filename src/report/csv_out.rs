//! Result rows as CSV: one row per operating point.
//!
//! Every number is written as the shortest text that reads back to the value
//! at the precision it was computed in: a GPU f32 result as an f32 (4.620838e3,
//! not the 4.62083837890625e3 its widening to f64 would print, digits that
//! were never computed), a CPU or f64 result as an f64.

use super::columns::{Cell, Column, Source, cell, columns};
use super::fastnum;
use super::frame::{ColumnKind, Frame};
use crate::engine::{Row, Status};
use crate::observe::Diagnostics;
use crate::schedule::Lane;
use anyhow::Result;

/// How the results are written: the columns (`report::columns`) and the
/// precision the reals were computed in.
#[derive(Clone, Debug)]
pub struct Layout<'a> {
    /// swept scalar parameters beyond viscosity and film width
    pub extra: &'a [&'static str],
    /// a sweep: the direction column
    pub sweep: bool,
    pub diag: &'a Diagnostics,
    /// the metrics were computed in f32
    pub f32: bool,
    pub columns: Vec<Column>,
}

impl<'a> Layout<'a> {
    pub fn new(extra: &'a [&'static str], sweep: bool, diag: &'a Diagnostics, f32: bool) -> Self {
        Layout {
            extra,
            sweep,
            diag,
            f32,
            columns: columns(extra, sweep, diag),
        }
    }
}

pub fn header(l: &Layout) -> Vec<String> {
    l.columns.iter().map(|c| c.name.clone()).collect()
}

/// The shortest text that round-trips at the computed precision.
pub fn num(x: f64, f32: bool) -> String {
    let mut o = Vec::with_capacity(24);
    put_num(&mut o, x, f32);
    String::from_utf8(o).expect("ASCII")
}

fn put_num(out: &mut Vec<u8>, x: f64, f32: bool) {
    if !x.is_finite() {
        out.extend_from_slice(b"NaN");
    } else if f32 {
        fastnum::put_f32(out, x as f32);
    } else {
        fastnum::put_f64(out, x);
    }
}

/// A parameter as the config's value reads (`{}`: 0.05, 1500).
fn put_param(out: &mut Vec<u8>, x: f64) {
    use std::io::Write;
    write!(out, "{x}").expect("a Vec takes it");
}

/// One CSV line (its newline included) appended to `out`, no allocation
/// but the `motion` text: no field needs quoting (numbers, model names,
/// `up`/`down`, `period-3`, `chaotic`, `ok`).
pub fn put_record(out: &mut Vec<u8>, lane: &Lane, k: usize, row: &Row, l: &Layout) {
    let ok = row.status == Status::Ok;
    let reals = row.m.reals();
    for (j, c) in l.columns.iter().enumerate() {
        if j > 0 {
            out.push(b',');
        }
        let v = match c.source {
            // the moments read once a row
            Source::Metric(i) => Cell::Real(if ok { reals[i] } else { f64::NAN }),
            s => cell(s, lane, k, row),
        };
        match v {
            Cell::Text(t) => out.extend_from_slice(t.as_bytes()),
            Cell::Owned(t) => out.extend_from_slice(t.as_bytes()),
            Cell::Param(x) => put_param(out, x),
            Cell::Real(x) => put_num(out, x, l.f32),
            Cell::Int(n) => fastnum::put_u64(out, n),
            Cell::Empty => {}
        }
    }
    out.push(b'\n');
}

/// The fields of one row (what `put_record` writes, split).
pub fn record(lane: &Lane, k: usize, row: &Row, l: &Layout) -> Vec<String> {
    let mut o = Vec::with_capacity(512);
    put_record(&mut o, lane, k, row, l);
    o.pop();
    String::from_utf8(o)
        .expect("ASCII")
        .split(',')
        .map(str::to_string)
        .collect()
}

/// The header line, its newline included.
pub fn header_line(l: &Layout) -> Vec<u8> {
    let mut h = header(l).join(",").into_bytes();
    h.push(b'\n');
    h
}

/// The lines of `items` (lane, its rows), formatted in parallel in chunks,
/// in order.
pub fn lines(lanes: &[Lane], items: &[(usize, &[Row])], l: &Layout) -> Vec<Vec<u8>> {
    use rayon::prelude::*;
    items
        .par_chunks(2048)
        .map(|chunk| {
            let mut buf = Vec::with_capacity(chunk.len() * 400);
            for (i, rows) in chunk {
                for (k, row) in rows.iter().enumerate() {
                    put_record(&mut buf, &lanes[*i], k, row, l);
                }
            }
            buf
        })
        .collect()
}

/// The whole CSV as bytes.
pub fn render(lanes: &[Lane], rows: &[Vec<Row>], l: &Layout) -> Result<Vec<u8>> {
    let items: Vec<(usize, &[Row])> = rows.iter().map(|r| r.as_slice()).enumerate().collect();
    let mut out = header_line(l);
    for part in lines(lanes, &items, l) {
        out.extend_from_slice(&part);
    }
    Ok(out)
}

/// The kept Poincaré section points of every row: the row's axis columns
/// (and direction), then `cycle` (1 = the oldest kept), `dte` (m) and
/// `dte_rate` (m/s) at the cycle's start ψ = 0.
pub fn render_sections(lanes: &[Lane], rows: &[Vec<Row>], l: &Layout) -> Result<Vec<u8>> {
    Ok(sections_table(lanes, rows, l).csv().into_bytes())
}

/// The section points as a table, typed as the Layout types its axes: one
/// row per kept point of every row that finished.
pub fn sections_table(lanes: &[Lane], rows: &[Vec<Row>], l: &Layout) -> Frame {
    let axes = &l.columns[..axis_len(l)];
    let mut kinds: Vec<(&str, ColumnKind)> = axes
        .iter()
        .map(|c| (c.name.as_str(), ColumnKind::of(c.kind, l.f32)))
        .collect();
    let rate = if l.f32 {
        ColumnKind::Real32
    } else {
        ColumnKind::Real
    };
    kinds.extend([
        ("cycle", ColumnKind::Int),
        ("dte", ColumnKind::Real),
        ("dte_rate", rate),
    ]);
    let mut f = Frame::typed(&kinds);
    for (lane, lr) in lanes.iter().zip(rows) {
        let dte_static = lane.phys.derived().dte_static;
        for (k, row) in lr.iter().enumerate() {
            if row.status != Status::Ok {
                continue;
            }
            let at: Vec<Cell> = axes.iter().map(|c| cell(c.source, lane, k, row)).collect();
            for (c, x) in row.diag.sections.iter().enumerate() {
                let mut r = at.clone();
                r.extend([
                    Cell::Int(c as u64 + 1),
                    Cell::Real(dte_static + x[0]),
                    Cell::Real(x[1]),
                ]);
                f.push_row(r);
            }
        }
    }
    f
}

/// The axis columns (and direction) a record starts with.
fn axis_len(l: &Layout) -> usize {
    l.columns
        .iter()
        .take_while(|c| super::columns::is_axis(c.source))
        .count()
}

/// The table of `records` (lane, row, the cells of `cols`), `cols`
/// inserted after the axis columns: the Layout's cells of each row (its
/// reals `NaN` where not finite, as its CSV says), typed as the Layout
/// types them.
fn table_with<'r>(
    l: &Layout,
    cols: &[(&str, ColumnKind)],
    records: impl Iterator<Item = (&'r Lane, &'r Row, Vec<Cell>)>,
) -> Frame {
    let at = axis_len(l);
    let mut kinds: Vec<(&str, ColumnKind)> = l
        .columns
        .iter()
        .map(|c| (c.name.as_str(), ColumnKind::of(c.kind, l.f32)))
        .collect();
    kinds.splice(at..at, cols.iter().copied());
    let mut f = Frame::typed(&kinds);
    for (lane, row, ins) in records {
        let mut r: Vec<Cell> = l
            .columns
            .iter()
            .map(|c| match cell(c.source, lane, 0, row) {
                Cell::Real(x) if !x.is_finite() => Cell::Real(f64::NAN),
                v => v,
            })
            .collect();
        r.splice(at..at, ins);
        f.push_row(r);
    }
    f
}

/// A grid with `[starts]`: one row per (operating point, attractor), after
/// the axes `attractor` (0 = largest basin), `attractors` (how many at this
/// point), `basin_fraction`, `starts` (how many of them), then the metrics
/// of the attractor's representative (its lowest start).
pub fn census_table(
    lanes: &[Lane],
    rows: &[Vec<Row>],
    census: &[super::census::PointCensus],
    l: &Layout,
) -> Frame {
    let records = census.iter().flat_map(|pc| {
        pc.attractors.iter().enumerate().map(move |(a, members)| {
            let i = pc.first + members[0];
            let ins = vec![
                Cell::Int(a as u64),
                Cell::Int(pc.attractors.len() as u64),
                Cell::Real(members.len() as f64 / pc.count as f64),
                Cell::Int(members.len() as u64),
            ];
            (&lanes[i], &rows[i][0], ins)
        })
    });
    use ColumnKind::{Exp, Int};
    table_with(
        l,
        &[
            ("attractor", Int),
            ("attractors", Int),
            ("basin_fraction", Exp),
            ("starts", Int),
        ],
        records,
    )
}

/// `--all-starts`: every instance, after the axes `start, dte0` (m, the
/// starting DTE), `rate0` (m/s), `phase0` (cycles), `attractor` (its
/// attractor in the census), then its own metrics.
pub fn all_starts_table(
    lanes: &[Lane],
    rows: &[Vec<Row>],
    census: &[super::census::PointCensus],
    l: &Layout,
) -> Frame {
    let records = census.iter().flat_map(|pc| {
        pc.of_start().into_iter().enumerate().map(move |(s, a)| {
            let i = pc.first + s;
            let lane = &lanes[i];
            let ins = vec![
                Cell::Int(lane.start as u64),
                Cell::Real(lane.phys.derived().dte_static + lane.init.e),
                Cell::Real(lane.init.v),
                Cell::Real(crate::model::physics::phase_real::<f64>(lane.init.psi)),
                Cell::Int(a as u64),
            ];
            (lane, &rows[i][0], ins)
        })
    });
    use ColumnKind::{Exp, Int};
    table_with(
        l,
        &[
            ("start", Int),
            ("dte0", Exp),
            ("rate0", Exp),
            ("phase0", Exp),
            ("attractor", Int),
        ],
        records,
    )
}
