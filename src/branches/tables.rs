//! The tables a branches run writes: one row per continuation point
//! (`branches.csv`), one per event (`<name>_events.csv`), one per overlap
//! interval (`<name>_overlap.csv`), the families' columns first, named as a
//! sweep names them.

use super::continuation::{Event, Point};
use super::{BranchOut, Family, Outcome, Overlap};
use crate::report::columns::Cell;
use crate::report::frame::{ColumnKind, Frame};

/// The family columns: model, viscosity, film width, then any other swept
/// scalar (`schedule::extra_columns`).
pub fn family_header(extra: &[&'static str]) -> Vec<String> {
    let mut h: Vec<String> = ["model", "viscosity", "film_width"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    h.extend(extra.iter().map(|s| s.to_string()));
    h
}

fn family_cells(f: &Family, extra: &[&'static str]) -> Vec<Cell> {
    let p = &f.lane.phys;
    let mut c = vec![
        Cell::Text(f.lane.opt.model.name()),
        Cell::Param(p.viscosity),
        Cell::Param(p.film_width),
    ];
    for k in extra {
        let spec = crate::config::param_spec(k).expect("a swept scalar");
        let mut q = p.clone();
        c.push(Cell::Param(*(spec.field)(&mut q)));
    }
    c
}

use ColumnKind::{Int, Real, Text};

pub const POINT_COLUMNS: &[(&str, ColumnKind)] = &[
    ("branch", Int),
    ("parent", Int),
    ("period", Int),
    ("speed_rpm", Real),
    ("dte", Real),
    ("dte_rate", Real),
    ("stable", Text),
    ("multiplier_1_re", Real),
    ("multiplier_1_im", Real),
    ("multiplier_2_re", Real),
    ("multiplier_2_im", Real),
    ("floquet_exponent", Real),
    ("orbit_residual", Real),
    ("rdte", Real),
    ("odte", Real),
    ("separated_fraction", Real),
    ("back_contact_fraction", Real),
    ("contact_changes", Int),
    ("arclength", Real),
];

pub const EVENT_COLUMNS: &[(&str, ColumnKind)] = &[
    ("branch", Int),
    ("period", Int),
    ("kind", Text),
    ("speed_rpm", Real),
    ("dte", Real),
    ("dte_rate", Real),
    ("multiplier_1_re", Real),
    ("multiplier_1_im", Real),
    ("multiplier_2_re", Real),
    ("multiplier_2_im", Real),
    ("stable_before", Text),
    ("stable_after", Text),
    ("detail", Text),
];

pub const OVERLAP_COLUMNS: &[(&str, ColumnKind)] = &[
    ("from_rpm", Real),
    ("to_rpm", Real),
    ("width_rpm", Real),
    ("from_kind", Text),
    ("to_kind", Text),
    ("stable_orbits", Int),
];

fn floquet(p: &Point, period: u32, teeth: f64) -> f64 {
    let t = 60.0 / (teeth * p.rpm);
    p.multipliers[0][0].hypot(p.multipliers[0][1]).ln() / (period as f64 * t)
}

fn flag(b: bool) -> Cell {
    Cell::Text(if b { "true" } else { "false" })
}

fn point_cells(b: &BranchOut, f: &Family, p: &Point) -> Vec<Cell> {
    let ds = f.lane.phys.derived().dte_static;
    let m = p.multipliers;
    vec![
        Cell::Int(b.id as u64),
        b.parent.map_or(Cell::Empty, |x| Cell::Int(x as u64)),
        Cell::Int(b.period as u64),
        Cell::Real(p.rpm),
        Cell::Real(p.x[0] + ds),
        Cell::Real(p.x[1]),
        flag(p.stable()),
        Cell::Real(m[0][0]),
        Cell::Real(m[0][1]),
        Cell::Real(m[1][0]),
        Cell::Real(m[1][1]),
        Cell::Real(floquet(p, b.period, f.lane.phys.teeth_pinion)),
        Cell::Real(p.residual),
        Cell::Real(p.metrics.rdte),
        Cell::Real(p.metrics.odte),
        Cell::Real(p.metrics.separated_fraction),
        Cell::Real(p.metrics.back_contact_fraction),
        Cell::Int(p.changes as u64),
        Cell::Real(p.s),
    ]
}

fn event_cells(b: &BranchOut, f: &Family, e: &Event) -> Vec<Cell> {
    let ds = f.lane.phys.derived().dte_static;
    let m = e.at.multipliers;
    vec![
        Cell::Int(b.id as u64),
        Cell::Int(b.period as u64),
        Cell::Text(e.kind.name()),
        Cell::Real(e.at.rpm),
        Cell::Real(e.at.x[0] + ds),
        Cell::Real(e.at.x[1]),
        Cell::Real(m[0][0]),
        Cell::Real(m[0][1]),
        Cell::Real(m[1][0]),
        Cell::Real(m[1][1]),
        flag(e.stable_before),
        flag(e.stable_after),
        Cell::Owned(e.detail.clone()),
    ]
}

/// The three tables as typed columns (points, events, overlap), each the
/// frame its CSV is written from (`Frame::csv`).
pub fn render(
    out: &Outcome,
    overlaps: &[Overlap],
    families: &[Family],
    extra: &[&'static str],
) -> (Frame, Frame, Frame) {
    let fh = family_header(extra);
    let table = |cols: &[(&str, ColumnKind)]| {
        let mut h: Vec<(&str, ColumnKind)> = fh
            .iter()
            .enumerate()
            .map(|(i, n)| (n.as_str(), if i == 0 { Text } else { Real }))
            .collect();
        h.extend_from_slice(cols);
        Frame::typed(&h)
    };
    let mut pts = table(POINT_COLUMNS);
    let mut evs = table(EVENT_COLUMNS);
    for b in &out.branches {
        let f = &families[b.family];
        let fc = family_cells(f, extra);
        for p in &b.points {
            let mut c = fc.clone();
            c.extend(point_cells(b, f, p));
            pts.push_row(c);
        }
        for e in &b.events {
            let mut c = fc.clone();
            c.extend(event_cells(b, f, e));
            evs.push_row(c);
        }
    }
    let mut ovl = table(OVERLAP_COLUMNS);
    for o in overlaps {
        let mut c = family_cells(&families[o.family], extra);
        c.extend([
            Cell::Real(o.from),
            Cell::Real(o.to),
            Cell::Real(o.to - o.from),
            Cell::Owned(o.from_kind.clone()),
            Cell::Owned(o.to_kind.clone()),
            Cell::Int(o.orbits as u64),
        ]);
        ovl.push_row(c);
    }
    (pts, evs, ovl)
}
