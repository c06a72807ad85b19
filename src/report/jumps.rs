//! Jump and overlap detection on pairs of up/down sweep branches.
//!
//! A lane pair is an up lane and a down lane with the same parameters. Both
//! walk the same speeds (in opposite orders); their ODTE at each speed is
//! compared on the ascending speed grid.
//!
//! - **Overlap region**: a maximal run of neighbouring speeds where the two
//!   branches' ODTE differ by more than `overlap_tolerance` relative to the
//!   smaller of the two (|up − down| > tol · min(up, down)). Runs separated
//!   by a single coinciding speed are merged (one grid point of agreement
//!   inside a multiple-solution regime is a crossing, not a gap). The range
//!   is reported as the lowest and highest speed of the run; its true ends
//!   lie within one grid step outside, so widths carry ± one step at each
//!   end.
//! - **Primary region**: the widest overlap region (in rpm); **second
//!   region**: the widest of those that lie wholly below the primary one
//!   (the superharmonic, near half the primary resonance speed).
//! - **Jump-up** of a region: the largest relative rise of ODTE between
//!   neighbouring speeds on the up branch, (o_k − o_{k−1}) / o_{k−1}, for k
//!   from the region's lowest speed to one point above its highest (the up
//!   branch leaves the lower solution at the top end of the overlap). The
//!   reported speed is the first speed on the new (higher) level.
//! - **Jump-down** of a region: the largest relative drop on the down
//!   branch walking down, (o_k − o_{k−1}) / o_k for the step from speed k to
//!   speed k−1, for k−1 from one point below the region's lowest speed to its
//!   highest. The reported speed is the first speed on the lower level.
//! - Without any overlap region the primary jumps are the largest rise and
//!   drop over the whole sweep, reported only when they exceed the tolerance
//!   (a resonance passed without hysteresis still shows where it is steep).

use crate::config::{Direction, param_spec};
use crate::engine::{Row, Status};
use crate::report::columns::Cell;
use crate::report::frame::{ColumnKind, Frame};
use crate::schedule::Lane;
use anyhow::Result;

/// One overlap region of a lane pair and the jumps that bound it.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Region {
    /// index into the ascending speeds of the lowest and highest speed where
    /// the branches differ; None when there is no overlap
    pub overlap: Option<(usize, usize)>,
    pub overlap_from_rpm: f64,
    pub overlap_to_rpm: f64,
    pub overlap_width_rpm: f64,
    /// number of speeds in the region
    pub overlap_points: usize,
    /// the largest |up − down| / min(up, down) inside the region
    pub max_split: f64,
    /// first speed on the higher level after the up branch's jump, and the
    /// relative rise
    pub jump_up: Option<(f64, f64)>,
    /// first speed on the lower level after the down branch's jump (walking
    /// down), and the relative drop
    pub jump_down: Option<(f64, f64)>,
}

/// Summary of one lane pair (same non-speed axes, up and down branches).
#[derive(Clone, Debug, Default)]
pub struct JumpSummary {
    /// index of the up lane and the down lane in the lane list
    pub up: Option<usize>,
    pub down: Option<usize>,
    /// the pair's speeds, ascending
    pub speeds: Vec<f64>,
    /// ODTE of the up and down branches on the ascending speeds (NaN where a
    /// row is not ok or the branch is missing)
    pub odte_up: Vec<f64>,
    pub odte_down: Vec<f64>,
    pub primary: Region,
    pub second: Region,
    /// every overlap region found, ascending in speed
    pub regions: Vec<(usize, usize)>,
}

/// ODTE on ascending speeds: a down lane's rows are reversed.
fn ascending_odte(lane: &Lane, rows: &[Row]) -> Vec<f64> {
    let mut v: Vec<f64> = rows
        .iter()
        .map(|r| {
            if r.status == Status::Ok {
                r.m.odte
            } else {
                f64::NAN
            }
        })
        .collect();
    if lane.direction == Some(Direction::Down) {
        v.reverse();
    }
    v
}

/// |a − b| relative to the smaller; NaN when either is missing.
pub fn split(a: f64, b: f64) -> f64 {
    if !(a.is_finite() && b.is_finite()) {
        return f64::NAN;
    }
    let lo = a.abs().min(b.abs());
    if lo == 0.0 {
        if a == b { 0.0 } else { f64::INFINITY }
    } else {
        (a - b).abs() / lo
    }
}

/// Maximal runs where the split exceeds tol, runs one coinciding point apart
/// merged.
pub fn overlap_runs(up: &[f64], down: &[f64], tol: f64) -> Vec<(usize, usize)> {
    let n = up.len().min(down.len());
    let mut runs: Vec<(usize, usize)> = vec![];
    for k in 0..n {
        if split(up[k], down[k]) > tol {
            match runs.last_mut() {
                Some(r) if k <= r.1 + 2 => r.1 = k,
                _ => runs.push((k, k)),
            }
        }
    }
    runs
}

/// Largest relative rise o[k]/o[k-1] − 1 for k in ks.
fn best_rise(o: &[f64], ks: impl Iterator<Item = usize>) -> Option<(usize, f64)> {
    let mut best: Option<(usize, f64)> = None;
    for k in ks {
        if k == 0 || k >= o.len() {
            continue;
        }
        let (a, b) = (o[k - 1], o[k]);
        if !(a.is_finite() && b.is_finite()) || a <= 0.0 {
            continue;
        }
        let r = (b - a) / a;
        if best.is_none_or(|(_, x)| r > x) {
            best = Some((k, r));
        }
    }
    best
}

/// Largest relative drop walking down, (o[k] − o[k−1]) / o[k], for the
/// step landing at k−1 = j, j in js. Returns (j, drop).
fn best_drop(o: &[f64], js: impl Iterator<Item = usize>) -> Option<(usize, f64)> {
    let mut best: Option<(usize, f64)> = None;
    for j in js {
        if j + 1 >= o.len() {
            continue;
        }
        let (hi, lo) = (o[j + 1], o[j]);
        if !(hi.is_finite() && lo.is_finite()) || hi <= 0.0 {
            continue;
        }
        let d = (hi - lo) / hi;
        if best.is_none_or(|(_, x)| d > x) {
            best = Some((j, d));
        }
    }
    best
}

/// The summary of one region (or of a sweep without overlap when run is None).
pub fn region(
    speeds: &[f64],
    up: &[f64],
    down: &[f64],
    run: Option<(usize, usize)>,
    tol: f64,
) -> Region {
    let n = speeds.len();
    match run {
        Some((lo, hi)) => {
            let ju = best_rise(up, lo.max(1)..=(hi + 1).min(n.saturating_sub(1)));
            let jd = best_drop(down, lo.saturating_sub(1)..=hi.min(n.saturating_sub(2)));
            let max_split = (lo..=hi)
                .map(|k| split(up[k], down[k]))
                .filter(|x| x.is_finite())
                .fold(0.0, f64::max);
            Region {
                overlap: Some((lo, hi)),
                overlap_from_rpm: speeds[lo],
                overlap_to_rpm: speeds[hi],
                overlap_width_rpm: speeds[hi] - speeds[lo],
                overlap_points: hi - lo + 1,
                max_split,
                jump_up: ju.map(|(k, r)| (speeds[k], r)),
                jump_down: jd.map(|(j, d)| (speeds[j], d)),
            }
        }
        None => {
            let ju = best_rise(up, 1..n).filter(|(_, r)| *r > tol);
            let jd = best_drop(down, 0..n.saturating_sub(1)).filter(|(_, d)| *d > tol);
            Region {
                jump_up: ju.map(|(k, r)| (speeds[k], r)),
                jump_down: jd.map(|(j, d)| (speeds[j], d)),
                ..Region::default()
            }
        }
    }
}

/// Pairs the lanes (the same point of the sweep's axes, `Lane::point`;
/// opposite directions) and summarises each pair. A lane without a partner
/// gets a summary with one branch only (no overlap, jumps of its own
/// direction).
pub fn summarize(lanes: &[Lane], rows: &[Vec<Row>], overlap_tolerance: f64) -> Vec<JumpSummary> {
    let key = |l: &Lane| l.point;
    let mut pairs: Vec<(usize, Option<usize>, Option<usize>)> = vec![];
    for (i, l) in lanes.iter().enumerate() {
        let k = key(l);
        let slot = match pairs.iter_mut().position(|p| {
            p.0 == k
                && match l.direction {
                    Some(Direction::Down) => p.2.is_none(),
                    _ => p.1.is_none(),
                }
        }) {
            Some(j) => j,
            None => {
                pairs.push((k, None, None));
                pairs.len() - 1
            }
        };
        match l.direction {
            Some(Direction::Down) => pairs[slot].2 = Some(i),
            _ => pairs[slot].1 = Some(i),
        }
    }
    pairs
        .into_iter()
        .map(|(_, up, down)| {
            let any = up.or(down).expect("a pair has a lane");
            let mut speeds = lanes[any].speeds.clone();
            speeds.sort_by(f64::total_cmp);
            let nan = vec![f64::NAN; speeds.len()];
            let ou = up
                .map(|i| ascending_odte(&lanes[i], &rows[i]))
                .unwrap_or_else(|| nan.clone());
            let od = down
                .map(|i| ascending_odte(&lanes[i], &rows[i]))
                .unwrap_or(nan);
            let regions = overlap_runs(&ou, &od, overlap_tolerance);
            let width = |r: &(usize, usize)| speeds[r.1] - speeds[r.0];
            let prim = regions
                .iter()
                .copied()
                .max_by(|a, b| width(a).total_cmp(&width(b)).then(a.1.cmp(&b.1)));
            let sec = prim.and_then(|p| {
                regions
                    .iter()
                    .copied()
                    .filter(|r| r.1 < p.0)
                    .max_by(|a, b| width(a).total_cmp(&width(b)).then(a.1.cmp(&b.1)))
            });
            let primary = region(&speeds, &ou, &od, prim, overlap_tolerance);
            let second = match sec {
                Some(s) => region(&speeds, &ou, &od, Some(s), overlap_tolerance),
                None => Region::default(),
            };
            JumpSummary {
                up,
                down,
                speeds,
                odte_up: ou,
                odte_down: od,
                primary,
                second,
                regions,
            }
        })
        .collect()
}

/// The jumps table: one row per lane pair (the CLI's CSV is written from
/// it). `extra` are the swept scalar parameters beyond viscosity and film
/// width (as in the rows CSV). `first_lane`: the global index of
/// `lanes[0]` (a shard's first lane), so `up_lane`/`down_lane` name the
/// same lanes in a shard as in one run.
pub fn table(s: &[JumpSummary], lanes: &[Lane], extra: &[&str], first_lane: usize) -> Frame {
    use ColumnKind::{Fixed, Int, Plain, Text};
    let mut h: Vec<(String, ColumnKind)> = vec![
        ("model".into(), Text),
        ("viscosity".into(), Plain),
        ("film_width".into(), Plain),
    ];
    h.extend(extra.iter().map(|x| (x.to_string(), Plain)));
    h.extend(
        [
            ("film_in_contact", Text),
            ("films", Text),
            ("speed_from_rpm", Plain),
            ("speed_to_rpm", Plain),
            ("speed_points", Int),
            ("speed_ratio", Fixed(6)),
        ]
        .map(|(n, k)| (n.to_string(), k)),
    );
    for r in ["primary", "second"] {
        for (c, k) in [
            ("jump_up_rpm", Plain),
            ("jump_up_rise", Plain),
            ("jump_down_rpm", Plain),
            ("jump_down_drop", Plain),
            ("overlap_from_rpm", Plain),
            ("overlap_to_rpm", Plain),
            ("overlap_width_rpm", Plain),
            ("overlap_points", Int),
            ("overlap_max_split", Plain),
        ] {
            h.push((format!("{r}_{c}"), k));
        }
    }
    h.push(("overlap_regions".into(), Text));
    h.push(("up_lane".into(), Int));
    h.push(("down_lane".into(), Int));
    let kinds: Vec<(&str, ColumnKind)> = h.iter().map(|(n, k)| (n.as_str(), *k)).collect();
    let mut f = Frame::typed(&kinds);
    let opt = |x: Option<f64>| x.map_or(Cell::Empty, Cell::Real);
    for js in s {
        let lane = &lanes[js.up.or(js.down).expect("a pair has a lane")];
        let mut phys = lane.phys.clone();
        let mut r = vec![
            Cell::Text(lane.opt.model.name()),
            Cell::Param(lane.phys.viscosity),
            Cell::Param(lane.phys.film_width),
        ];
        for key in extra {
            r.push(Cell::Param(*(param_spec(key).expect("known").field)(
                &mut phys,
            )));
        }
        r.push(Cell::Text(if lane.opt.film_in_contact {
            "true"
        } else {
            "false"
        }));
        r.push(Cell::Owned(format!("{:?}", lane.opt.films).to_lowercase()));
        let n = js.speeds.len();
        r.push(opt(js.speeds.first().copied()));
        r.push(opt(js.speeds.last().copied()));
        r.push(Cell::Int(n as u64));
        r.push(opt((n > 1).then(|| {
            (js.speeds[n - 1] / js.speeds[0]).powf(1.0 / (n - 1) as f64)
        })));
        for g in [&js.primary, &js.second] {
            let o = g.overlap.is_some();
            r.push(opt(g.jump_up.map(|x| x.0)));
            r.push(opt(g.jump_up.map(|x| x.1)));
            r.push(opt(g.jump_down.map(|x| x.0)));
            r.push(opt(g.jump_down.map(|x| x.1)));
            r.push(opt(o.then_some(g.overlap_from_rpm)));
            r.push(opt(o.then_some(g.overlap_to_rpm)));
            r.push(if o {
                Cell::Real(g.overlap_width_rpm)
            } else if js.up.is_some() && js.down.is_some() {
                Cell::Real(0.0)
            } else {
                Cell::Empty
            });
            r.push(Cell::Int(g.overlap_points as u64));
            r.push(opt(o.then_some(g.max_split)));
        }
        let regions = js
            .regions
            .iter()
            .map(|(a, b)| format!("{:.0}-{:.0}", js.speeds[*a], js.speeds[*b]))
            .collect::<Vec<_>>()
            .join(" ");
        r.push(if regions.is_empty() {
            Cell::Empty
        } else {
            Cell::Owned(regions)
        });
        let lane_cell =
            |x: Option<usize>| x.map_or(Cell::Empty, |x| Cell::Int((first_lane + x) as u64));
        r.push(lane_cell(js.up));
        r.push(lane_cell(js.down));
        f.push_row(r);
    }
    f
}

/// The jumps CSV, written from `table`.
pub fn render(
    s: &[JumpSummary],
    lanes: &[Lane],
    extra: &[&str],
    first_lane: usize,
) -> Result<Vec<u8>> {
    Ok(table(s, lanes, extra, first_lane).csv().into_bytes())
}
