//! An orbit's shape, from one period of the CPU path in f64 from its fixed
//! point (the run's stepping and contact events, the same map): its contact
//! regions' changes per period and its nearest approach to a flank, read
//! off every leg's Hermite (its critical points: a sample lands beside an
//! extremum, not on it), and the metrics of four periods' samples.
//!
//! A grazing (MODEL.md §12) is where the orbit's sequence of contact
//! regions changes: an extremum of DTE on a flight reaches a flank (a
//! contact appears), or a contact's deepest point leaves it (one
//! vanishes). `graze_gap` is the extremum nearest a flank: a flight's
//! turning point short of it (> 0, m) or a contact's turning point (its
//! depth, < 0); at a located grazing it is ~0.

use crate::config::Simulation;
use crate::model::physics::{CONTACT_BACK, CONTACT_DRIVE};
use crate::model::{Params, Speed};
use crate::observe::moments::Metrics;
use crate::schedule::Lane;
use crate::solver::{Start, Window, run_lane};
use crate::stepping::events::critical_points;
use crate::stepping::mesh_locked::MeshLocked;
use std::sync::{Arc, Mutex};

#[derive(Clone, Debug, Default, PartialEq)]
pub struct Shape {
    pub changes: u32,
    pub graze_gap: f64,
    /// the metrics of four periods' samples
    pub metrics: Metrics<f64>,
}

/// What the legs tell of the orbit while it runs: its region changes, and
/// of its extrema (DTE' = 0 inside a leg) the one nearest a flank: a
/// flight's maximum below the drive flank or minimum above the back flank
/// (its gap, > 0), a contact's turning points (their depth, < 0).
#[derive(Default)]
struct Tally {
    changes: u32,
    nearest: Option<f64>,
}

/// The extrema of e inside a leg's Hermite from (e0, v0) to (e1, v1) over
/// h.
fn leg_extrema(e0: f64, v0: f64, e1: f64, v1: f64, h: f64) -> Vec<f64> {
    let de = e1 - e0;
    let c1 = h * v0;
    let c2 = 3.0 * de - h * (2.0 * v0 + v1);
    let c3 = h * (v0 + v1) - 2.0 * de;
    let cr = critical_points(c1, c2, c3);
    let mut out = vec![];
    if cr.real {
        for t in [cr.t1, cr.t2] {
            if t > 0.0 && t < 1.0 {
                let e = e0 + t * (c1 + t * (c2 + t * c3));
                out.push(e);
            }
        }
    }
    out
}

/// Periods of the orbit the shape is read over.
const PERIODS: u32 = 4;

/// The orbit through x of period n mesh cycles at rpm.
pub fn shape(lane: &Lane, sim: &Simulation, x: [f64; 2], rpm: f64, n: u32) -> Shape {
    let one = Lane {
        speeds: vec![rpm],
        ..lane.clone()
    };
    let (substeps, _, _) = crate::engine::plan_substeps(std::slice::from_ref(&one), sim);
    let p: Params<f64> = Params::new(&one.phys, &one.opt);
    let speeds: Vec<Speed<f64>> = crate::engine::lane_speeds(&one, sim, substeps[0]);
    let drive = -p.delta_s;
    let back = -p.delta_s - 2.0 * p.b;
    let tally = Arc::new(Mutex::new(Tally::default()));
    let t2 = tally.clone();
    let hook = Box::new(
        move |e0: f64, v0: f64, e1: f64, v1: f64, h: f64, r0: u32, r1: u32| {
            let mut t = t2.lock().expect("no panic holds it");
            let c0 = r0 & 3;
            for e in leg_extrema(e0, v0, e1, v1, h) {
                // in contact: its depth at a turning point (a brief
                // contact's deepest, a long one's shallowest: either
                // reaches the flank where the contact vanishes or a
                // separation appears); apart: a turning point's gap to
                // either flank (a flight's approach to one, a brief
                // separation's dip from the other)
                let vs = match c0 {
                    CONTACT_DRIVE => [-(e - drive), f64::NAN],
                    CONTACT_BACK => [-(back - e), f64::NAN],
                    _ => [drive - e, e - back],
                };
                for v in vs.into_iter().filter(|v| v.is_finite()) {
                    if t.nearest.is_none_or(|n| v.abs() < n.abs()) {
                        t.nearest = Some(v);
                    }
                }
            }
            if r1 & 3 != c0 {
                t.changes += 1;
            }
        },
    );
    let mut st = MeshLocked::<f64>::new(substeps[0], sim.contact_events).with_leg_hook(hook);
    // four periods' samples: the window ends within a sample of a period's
    // end, so a change there can fall inside or out; over four the count
    // per period rounds to the same whole number
    let samples =
        (PERIODS as f64 * n as f64 * crate::orbit::mesh_period(&one, rpm) / sim.dt).floor() as u32;
    let (m, _) = run_lane(
        &p,
        &speeds,
        Window {
            discard: 0,
            average: samples.max(2),
        },
        &mut st,
        Start {
            e: x[0],
            v: x[1],
            ..Start::default()
        },
        |_| {},
    );
    drop(st);
    let t = tally.lock().expect("no panic holds it");
    let gap = t.nearest.unwrap_or(f64::NAN);
    Shape {
        changes: (t.changes as f64 / PERIODS as f64).round() as u32,
        graze_gap: gap,
        metrics: m.first().copied().unwrap_or_default(),
    }
}
