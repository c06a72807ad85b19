//! The attractor census of a grid with `[starts]`: the K instances of each
//! operating point (its starts, consecutive lanes of one `Lane::point`)
//! grouped into the attractors they settled on, on the host, the same code
//! for every backend.
//!
//! Two instances are on the same attractor when:
//! - both are periodic (the section found a period): the same period and the
//!   same orbit, its last `period` section points matching up to a cyclic
//!   shift (a period-n orbit seen from a different cycle is the same orbit)
//!   within `ORBIT_REL` of the orbit's size or `ORBIT_ABS`. The period is
//!   read at that tolerance too (`orbit_period`): the section's own test is
//!   far tighter (1e-14 m in f64), and a period-1 orbit that a start
//!   reaches slowly, spiralling in with a complex multiplier, still repeats
//!   only every 7 cycles at 4e-14 m after the census config's discard
//!   (measured: MWF 2582 rpm 0.12 Pa s, CPU f64, 5 of 32 starts);
//! - otherwise (one or both without a period): ODTE within `ODTE_REL`, the
//!   separated fraction within `SEP_ABS`, and, with the Lyapunov exponent,
//!   not one clearly chaotic (above `CHAOS_THRESHOLD`) and the other clearly
//!   contracting (below −`CHAOS_THRESHOLD`). A periodic instance may join a
//!   non-periodic one: on a long-period or slowly settling motion some
//!   starts' windows show the period and others' do not (measured: MWF
//!   0.25 Pa s, 2200 and 3700 rpm, period 9 and 20 in 4 of 10 starts of the
//!   same motion, ODTE within 5e-4);
//! - neither finished (diverged): one group of its own.
//!
//! Grouping is
//! greedy in start order against each group's representative (its lowest
//! start), so it depends on the rows alone; attractor 0 is the largest
//! basin (ties: the lower representative).

use crate::engine::{Row, Status};
use crate::observe::lyapunov::CHAOS_THRESHOLD;
use crate::schedule::Lane;

/// Orbit points of one periodic attractor from different starts agree to
/// the stepping's rounding (mesh-locked in contact: 1e-12 m in f32, 1e-20 m
/// in f64, tests/dynamics.rs), distinct orbits by micrometres.
pub const ORBIT_REL: f64 = 1e-3;
pub const ORBIT_ABS: f64 = 1e-9;
/// Refined orbits (`[diagnostics] orbits`) are fixed points to their
/// residual |F| (at most 1e-12 m in f64, 1e-10 m in f32), so to within
/// `orbit::error_bound` of the exact one (|F| / min|1 − μ_i|, capped at a
/// thousandth of the orbit's magnitude where a multiplier is near 1: in
/// f32 |μ| is known to ~1e-3, and an uncapped bound merged distinct
/// attractors a few µm apart): two rows are one attractor exactly when
/// their points coincide, up to a cyclic shift, within four times the sum
/// of those bounds, and never less than this (measured: a weakly stable
/// period-12 orbit, |μ1| = 0.96–0.98, reached from four starts in f32
/// agrees to ~1e-8 m, distinct attractors differ by micrometres).
pub const ORBIT_REFINED: f64 = 1e-9;

/// How far a refined orbit's points can be from the exact orbit's (m).
fn refined_error(r: &Row, inv_wn: f64) -> f64 {
    r.diag.orbit.map_or(f64::INFINITY, |o| {
        crate::orbit::error_bound(
            o.residual,
            o.multipliers,
            crate::orbit::magnitude(&r.diag.sections, 1.0 / inv_wn),
        )
    })
}
/// Non-periodic attractors: a chaotic window's statistics scatter from one
/// trajectory to the next (measured on the MWF η 0.25 down sweeps, 4000
/// samples: ODTE 8e-4, separated fraction 5e-3 between CPU f64 and GPU
/// f32; README "Attractor census" for the census's own measurements); the
/// two branches of the overlap differ by a factor of ~5 in ODTE.
pub const ODTE_REL: f64 = 0.05;
pub const SEP_ABS: f64 = 0.05;

/// The census of one operating point: its attractors (member indices into
/// the point's instances, representative first), largest basin first.
#[derive(Clone, Debug, PartialEq)]
pub struct PointCensus {
    /// the point's first lane in the grid's lane list
    pub first: usize,
    pub count: usize,
    pub attractors: Vec<Vec<usize>>,
}

impl PointCensus {
    /// The attractor of each instance of the point.
    pub fn of_start(&self) -> Vec<usize> {
        let mut v = vec![0; self.count];
        for (a, m) in self.attractors.iter().enumerate() {
            for &i in m {
                v[i] = a;
            }
        }
        v
    }
}

/// Orbit distance of two periodic rows of the same period: the smallest,
/// over cyclic shifts, of the largest difference of their last `period`
/// points (DTE and rate / ω_n).
fn orbit_distance(a: &[[f64; 2]], b: &[[f64; 2]], p: usize, inv_wn: f64) -> f64 {
    let (a, b) = (&a[a.len() - p..], &b[b.len() - p..]);
    (0..p)
        .map(|s| {
            (0..p)
                .map(|i| {
                    let (x, y) = (a[i], b[(i + s) % p]);
                    (x[0] - y[0]).abs().max((x[1] - y[1]).abs() * inv_wn)
                })
                .fold(0.0, f64::max)
        })
        .fold(f64::INFINITY, f64::min)
}

fn orbit_size(a: &[[f64; 2]], p: usize, inv_wn: f64) -> f64 {
    a[a.len() - p..]
        .iter()
        .map(|x| x[0].abs().max(x[1].abs() * inv_wn))
        .fold(0.0, f64::max)
}

/// The smallest divisor d of the period p with which the orbit's last p
/// points repeat within the census's orbit tolerance.
fn orbit_period(a: &[[f64; 2]], p: usize, inv_wn: f64) -> usize {
    let tol = (ORBIT_REL * orbit_size(a, p, inv_wn)).max(ORBIT_ABS);
    crate::observe::poincare::repeat_divisor(a, p, inv_wn, tol)
}

/// Whether two instances of one point are on the same attractor (above).
pub fn same_attractor(a: &Row, b: &Row, inv_wn: f64) -> bool {
    let (oa, ob) = (a.status == Status::Ok, b.status == Status::Ok);
    if !oa || !ob {
        return oa == ob;
    }
    // a refined orbit: the row's own where it converged stable; a row whose
    // orbit came out unstable was not on it, and is grouped by its
    // statistics
    let refined = |r: &Row| r.diag.orbit.map(|o| o.stable());
    if let (Some(ra), Some(rb)) = (refined(a), refined(b))
        && ra
        && rb
    {
        let period = |r: &Row| r.diag.orbit.map_or(0, |o| o.period as usize);
        let (pa, pb) = (period(a), period(b));
        let (sa, sb) = (&a.diag.sections, &b.diag.sections);
        if sa.len() == pa && sb.len() == pb {
            let tol =
                (4.0 * (refined_error(a, inv_wn) + refined_error(b, inv_wn))).max(ORBIT_REFINED);
            return pa == pb && orbit_distance(sa, sb, pa, inv_wn) <= tol;
        }
    }
    let stable_or_unrefined = |r: &Row| refined(r) != Some(false);
    let (pa, pb) = (a.diag.period as usize, b.diag.period as usize);
    let periodic =
        |r: &Row, p: usize| p > 0 && r.diag.sections.len() >= p && stable_or_unrefined(r);
    match (periodic(a, pa), periodic(b, pb)) {
        (true, true) => {
            let (sa, sb) = (&a.diag.sections, &b.diag.sections);
            let (pa, pb) = (orbit_period(sa, pa, inv_wn), orbit_period(sb, pb, inv_wn));
            if pa != pb {
                return false;
            }
            let scale = orbit_size(sa, pa, inv_wn).max(orbit_size(sb, pb, inv_wn));
            orbit_distance(sa, sb, pa, inv_wn) <= (ORBIT_REL * scale).max(ORBIT_ABS)
        }
        _ => {
            let (x, y) = (a.m.odte, b.m.odte);
            if (x - y).abs() > ODTE_REL * x.abs().max(y.abs()) {
                return false;
            }
            if (a.m.separated_fraction - b.m.separated_fraction).abs() > SEP_ABS {
                return false;
            }
            match (a.diag.lyapunov, b.diag.lyapunov) {
                (Some(x), Some(y)) => {
                    !((x > CHAOS_THRESHOLD && y < -CHAOS_THRESHOLD)
                        || (y > CHAOS_THRESHOLD && x < -CHAOS_THRESHOLD))
                }
                _ => true,
            }
        }
    }
}

/// The census of the instances `rows` of one point (in start order).
pub fn classify(rows: &[&Row], inv_wn: f64) -> Vec<Vec<usize>> {
    let mut groups: Vec<Vec<usize>> = vec![];
    for (i, r) in rows.iter().enumerate() {
        match groups
            .iter_mut()
            .find(|g| same_attractor(rows[g[0]], r, inv_wn))
        {
            Some(g) => g.push(i),
            None => groups.push(vec![i]),
        }
    }
    // largest basin first; a stable sort keeps the lower representative
    // first among equals
    groups.sort_by_key(|g| std::cmp::Reverse(g.len()));
    groups
}

/// The census of every point of a grid run (its lanes in point order,
/// each point's starts consecutive).
pub fn census(lanes: &[Lane], rows: &[Vec<Row>]) -> Vec<PointCensus> {
    let mut out = vec![];
    let mut i = 0;
    while i < lanes.len() {
        let mut j = i + 1;
        while j < lanes.len() && lanes[j].point == lanes[i].point {
            j += 1;
        }
        let inv_wn = 1.0 / lanes[i].phys.derived().omega_n;
        let pr: Vec<&Row> = (i..j).map(|k| &rows[k][0]).collect();
        out.push(PointCensus {
            first: i,
            count: j - i,
            attractors: classify(&pr, inv_wn),
        });
        i = j;
    }
    out
}
