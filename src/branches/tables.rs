//! The tables a branches run writes: one row per continuation point
//! (`branches.csv`), one per event (`<name>_events.csv`), one per overlap
//! interval (`<name>_overlap.csv`), the families' columns first, named as a
//! sweep names them.

use super::continuation::{Event, Point};
use super::{BranchOut, Family, Outcome, Overlap};
use crate::report::csv_out::num;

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

fn family_cells(f: &Family, extra: &[&'static str]) -> Vec<String> {
    let p = &f.lane.phys;
    let mut c = vec![
        f.lane.opt.model.name().to_string(),
        num(p.viscosity, false),
        num(p.film_width, false),
    ];
    for k in extra {
        let spec = crate::config::param_spec(k).expect("a swept scalar");
        let mut q = p.clone();
        c.push(num(*(spec.field)(&mut q), false));
    }
    c
}

pub const POINT_COLUMNS: &[&str] = &[
    "branch",
    "parent",
    "period",
    "speed_rpm",
    "dte",
    "dte_rate",
    "stable",
    "multiplier_1_re",
    "multiplier_1_im",
    "multiplier_2_re",
    "multiplier_2_im",
    "floquet_exponent",
    "orbit_residual",
    "rdte",
    "odte",
    "separated_fraction",
    "back_contact_fraction",
    "contact_changes",
    "arclength",
];

pub const EVENT_COLUMNS: &[&str] = &[
    "branch",
    "period",
    "kind",
    "speed_rpm",
    "dte",
    "dte_rate",
    "multiplier_1_re",
    "multiplier_1_im",
    "multiplier_2_re",
    "multiplier_2_im",
    "stable_before",
    "stable_after",
    "detail",
];

pub const OVERLAP_COLUMNS: &[&str] = &[
    "from_rpm",
    "to_rpm",
    "width_rpm",
    "from_kind",
    "to_kind",
    "stable_orbits",
];

fn csv_line(cells: &[String]) -> String {
    let mut w = csv::WriterBuilder::new().from_writer(vec![]);
    w.write_record(cells).expect("to memory");
    String::from_utf8(w.into_inner().expect("to memory")).expect("UTF-8")
}

fn floquet(p: &Point, period: u32, teeth: f64) -> f64 {
    let t = 60.0 / (teeth * p.rpm);
    p.multipliers[0][0].hypot(p.multipliers[0][1]).ln() / (period as f64 * t)
}

fn point_cells(b: &BranchOut, f: &Family, p: &Point) -> Vec<String> {
    let ds = f.lane.phys.derived().dte_static;
    let m = p.multipliers;
    vec![
        b.id.to_string(),
        b.parent.map(|x| x.to_string()).unwrap_or_default(),
        b.period.to_string(),
        num(p.rpm, false),
        num(p.x[0] + ds, false),
        num(p.x[1], false),
        p.stable().to_string(),
        num(m[0][0], false),
        num(m[0][1], false),
        num(m[1][0], false),
        num(m[1][1], false),
        num(floquet(p, b.period, f.lane.phys.teeth_pinion), false),
        num(p.residual, false),
        num(p.metrics.rdte, false),
        num(p.metrics.odte, false),
        num(p.metrics.separated_fraction, false),
        num(p.metrics.back_contact_fraction, false),
        p.changes.to_string(),
        num(p.s, false),
    ]
}

fn event_cells(b: &BranchOut, f: &Family, e: &Event) -> Vec<String> {
    let ds = f.lane.phys.derived().dte_static;
    let m = e.at.multipliers;
    vec![
        b.id.to_string(),
        b.period.to_string(),
        e.kind.name().to_string(),
        num(e.at.rpm, false),
        num(e.at.x[0] + ds, false),
        num(e.at.x[1], false),
        num(m[0][0], false),
        num(m[0][1], false),
        num(m[1][0], false),
        num(m[1][1], false),
        e.stable_before.to_string(),
        e.stable_after.to_string(),
        e.detail.clone(),
    ]
}

/// The three tables as CSV text: points, events, overlap.
pub fn render(
    out: &Outcome,
    overlaps: &[Overlap],
    families: &[Family],
    extra: &[&'static str],
) -> (String, String, String) {
    let fh = family_header(extra);
    let header = |cols: &[&str]| {
        let mut h = fh.clone();
        h.extend(cols.iter().map(|s| s.to_string()));
        csv_line(&h)
    };
    let mut pts = header(POINT_COLUMNS);
    let mut evs = header(EVENT_COLUMNS);
    for b in &out.branches {
        let f = &families[b.family];
        let fc = family_cells(f, extra);
        for p in &b.points {
            let mut c = fc.clone();
            c.extend(point_cells(b, f, p));
            pts += &csv_line(&c);
        }
        for e in &b.events {
            let mut c = fc.clone();
            c.extend(event_cells(b, f, e));
            evs += &csv_line(&c);
        }
    }
    let mut ovl = header(OVERLAP_COLUMNS);
    for o in overlaps {
        let mut c = family_cells(&families[o.family], extra);
        c.extend([
            num(o.from, false),
            num(o.to, false),
            num(o.to - o.from, false),
            o.from_kind.clone(),
            o.to_kind.clone(),
            o.orbits.to_string(),
        ]);
        ovl += &csv_line(&c);
    }
    (pts, evs, ovl)
}
