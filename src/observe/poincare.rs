//! The Poincaré section (MODEL.md §10): the state at every cycle start
//! ψ = 0 of the averaging window, the last P of them kept in a ring per
//! operating point; CPU twin of shaders/observe/poincare.wgsl. Under
//! mesh-locked stepping a cycle start is a step boundary; under
//! sample-locked stepping it is the Hermite value inside the step that
//! wraps. The period and the spread are read off the kept points on the
//! host (`classify`), the same code for every backend.

use crate::model::Real;

/// Most points a ring may keep (`[diagnostics] poincare_points`).
pub const MAX_POINTS: u32 = 256;

/// Add a section point to a ring of `ring.len()` slots, `count` points seen.
pub fn poincare_add<R: Real>(ring: &mut [[R; 2]], count: &mut u32, e: R, v: R) {
    if !ring.is_empty() {
        let slot = (*count as usize) % ring.len();
        ring[slot] = [e, v];
    }
    *count = count.saturating_add(1);
}

/// The kept points oldest first (min(count, P) of them), widened.
pub fn chronological<R: Real>(ring: &[[R; 2]], count: u32) -> Vec<[f64; 2]> {
    let p = ring.len();
    if p == 0 {
        return vec![];
    }
    let n = (count as usize).min(p);
    let first = if (count as usize) > p {
        count as usize % p
    } else {
        0
    };
    (0..n)
        .map(|i| {
            let x = ring[(first + i) % p];
            [x[0].f64(), x[1].f64()]
        })
        .collect()
}

/// Repetition tolerance relative to the points' spread: points of a
/// period-n orbit coincide to rounding, those of a chaotic or unsettled
/// motion are spread over their range; 1e-4 of it tells the two apart with
/// four decades to spare either way (MODEL.md §10; measured in
/// tests/dynamics.rs).
pub const PERIOD_REL: f64 = 1e-4;

/// The floor below which two section points are the same whatever the
/// spread: above each precision's rounding of a periodic orbit's section
/// (f64: ≤ 1e-18 m under mesh-locked stepping, f32: ≤ 4e-12 m, measured in
/// tests/dynamics.rs), far below any real difference of orbits. With
/// contact events located, f32 rounds each crossing's time on its f32
/// Hermite, and an impacting orbit's section scatters by up to 1.5e-10 m
/// where it contracts slowly (MWF 0.25 Pa s down sweep, 1500–1900 rpm,
/// −415 1/s: measured, tests/events.rs): its floor is 1e-9 m, still a
/// thousandth of the micrometres that part distinct orbits. (f64 located:
/// ≤ 6e-19 m on the same sweep.)
pub fn period_floor(f32_precision: bool, located: bool) -> f64 {
    match (f32_precision, located) {
        (true, false) => 1e-10,
        (true, true) => 1e-9,
        (false, _) => 1e-14,
    }
}

/// The smallest divisor d of p with which the last p points repeat within
/// `tol` (the larger of the DTE and rate·`inv_wn` differences), p where
/// none does: a period-p orbit's own period.
pub fn repeat_divisor(points: &[[f64; 2]], p: usize, inv_wn: f64, tol: f64) -> usize {
    let pts = &points[points.len() - p..];
    (1..p)
        .filter(|d| p.is_multiple_of(*d))
        .find(|&d| {
            (d..p).all(|i| {
                let (x, y) = (pts[i], pts[i - d]);
                (x[0] - y[0]).abs().max((x[1] - y[1]).abs() * inv_wn) <= tol
            })
        })
        .unwrap_or(p)
}

/// period (0: none up to P/2) and spread (max − min of the kept DTE
/// deviations, m) of the kept points. The rate is compared as v / ω_n, a
/// length like DTE.
pub fn classify(points: &[[f64; 2]], omega_n: f64, floor: f64) -> (u32, f64) {
    if points.is_empty() {
        return (0, f64::NAN);
    }
    let lo = points.iter().map(|x| x[0]).fold(f64::INFINITY, f64::min);
    let hi = points
        .iter()
        .map(|x| x[0])
        .fold(f64::NEG_INFINITY, f64::max);
    let spread = hi - lo;
    let vlo = points.iter().map(|x| x[1]).fold(f64::INFINITY, f64::min);
    let vhi = points
        .iter()
        .map(|x| x[1])
        .fold(f64::NEG_INFINITY, f64::max);
    let tol = (PERIOD_REL * spread.max((vhi - vlo) / omega_n)).max(floor);
    let n = points.len();
    // a period needs at least two repetitions in the ring
    for period in 1..=n / 2 {
        let repeats = (period..n).all(|i| {
            let (a, b) = (points[i], points[i - period]);
            (a[0] - b[0]).abs() <= tol && ((a[1] - b[1]) / omega_n).abs() <= tol
        });
        if repeats {
            return (period as u32, spread);
        }
    }
    (0, spread)
}
