//! The cuts of a mesh cycle (MODEL.md §10): every phase at which the
//! right-hand side jumps in time, found once per instance. ψ = 0 (a pair
//! enters, the double zone starts), ψ = ε − 1 (the double zone ends) and,
//! with friction, every phase at which u_s of a pair in contact changes sign
//! (the Coulomb force turns over): the pitch point in closed form for the
//! exact profile, by root finding on the series for `fourier30`, whose
//! series crosses the pitch point spuriously near ψ = 1 too. The contact
//! onset and separation depend on the state and are not cuts.
//!
//! Between two cuts the zone and the friction signs are constant: a segment
//! carries them as its regime, so the mesh-locked stepper evaluates every
//! stage of a step that ends on a cut on the segment's own side of the jump.

use crate::model::params::MAX_SEG;
use crate::model::physics::{FLAG_FOURIER, FLAG_FRICTION, PHASE_SCALE, contact_point, pair_at};
use crate::model::{Params, Real, Speed};

/// Cut phases (u32 fractions of a cycle, ascending, the first 0) and the
/// regime of the segment that starts at each.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct Cuts {
    pub start: Vec<u32>,
    pub regime: Vec<u32>,
}

/// Regime bits of a segment: the double zone, then sign(u_s) + 1 of the new
/// pair (2 bits) and of the old pair (2 bits).
pub const REGIME_DOUBLE: u32 = 1;
pub const REGIME_SIGN_NEW_SHIFT: u32 = 1;
pub const REGIME_SIGN_OLD_SHIFT: u32 = 3;

fn sign_code(x: f64) -> u32 {
    if x > 0.0 {
        2
    } else if x < 0.0 {
        0
    } else {
        1
    }
}

/// The regime of the phase ψ (in [0, 1)): zone and the pairs' sliding signs.
pub fn regime_at(p: &Params<f64>, psi: f64) -> u32 {
    let zone = p.zone_u as f64 * PHASE_SCALE;
    let s = contact_point(p, psi);
    let mut r = 0;
    if psi < zone {
        r |= REGIME_DOUBLE;
    }
    r |= sign_code(pair_at(p, s, 1.0).u_s) << REGIME_SIGN_NEW_SHIFT;
    r |= sign_code(pair_at(p, s + p.p_b, 1.0).u_s) << REGIME_SIGN_OLD_SHIFT;
    r
}

/// Where u_s of a pair in contact changes sign, phases in (0, 1): the new
/// pair over the whole cycle, the old one within the double zone. Sliding
/// reverses where ω_p ρ_p = ω_g ρ_g, independent of the speed.
pub fn reversals(p: &Params<f64>) -> Vec<f64> {
    let zone = p.zone_u as f64 * PHASE_SCALE;
    let mut out = vec![];
    if p.flags & FLAG_FOURIER == 0 {
        // ρ_p0 + s = r (ρ_g0 - s), r = z_p / z_g
        let r = p.gear_ratio;
        let s_star = (r * p.rho_g0 - p.rho_p0) / (1.0 + r);
        let psi_new = s_star / p.p_b;
        if psi_new > 0.0 && psi_new < 1.0 {
            out.push(psi_new);
        }
        let psi_old = psi_new - 1.0;
        if psi_old > 0.0 && psi_old < zone {
            out.push(psi_old);
        }
    } else {
        scan(p, 0.0, 0.0, 1.0, &mut out);
        if zone > 0.0 {
            scan(p, p.p_b, 0.0, zone, &mut out);
        }
    }
    out.sort_by(f64::total_cmp);
    out
}

/// Sign changes of u_s of a pair at s(ψ) + offset for ψ in [lo, hi): a fine
/// scan plus bisection (sign is what friction sees).
fn scan(p: &Params<f64>, offset: f64, lo: f64, hi: f64, out: &mut Vec<f64>) {
    let us = |psi: f64| pair_at(p, contact_point(p, psi) + offset, 1.0).u_s;
    let n = 20000;
    let mut a = lo;
    let mut fa = us(a);
    for i in 1..=n {
        let b = lo + (hi - lo) * i as f64 / n as f64;
        let fb = us(b);
        if (fa < 0.0) != (fb < 0.0) && fa != 0.0 {
            let (mut x0, mut x1) = (a, b);
            for _ in 0..60 {
                let m = 0.5 * (x0 + x1);
                if (us(m) < 0.0) == (fa < 0.0) {
                    x0 = m
                } else {
                    x1 = m
                }
            }
            if x1 > lo && x1 < hi {
                out.push(x1);
            }
        }
        a = b;
        fa = fb;
    }
}

impl Cuts {
    /// The most cuts any half-open phase window of `len` units holds (on
    /// the circle of one cycle): how many segment ends one sample interval
    /// can meet, for the loop budget.
    pub fn most_in_window(&self, len: u64) -> u32 {
        let cycle = 1u64 << 32;
        let n = self.start.len();
        let at = |i: usize| self.start[i % n] as u64 + (i / n) as u64 * cycle;
        (0..n)
            .map(|i| (i..i + 2 * n).take_while(|&j| at(j) < at(i) + len).count() as u32)
            .max()
            .unwrap_or(0)
    }
}

/// The cuts of an instance. A cycle with a single cut (contact ratio 1 and
/// no friction) gets a second one at ψ = 1/2, where nothing jumps, so that
/// no segment spans a whole cycle (whose length does not fit a u32).
pub fn cuts(p: &Params<f64>) -> Cuts {
    let mut start: Vec<u32> = vec![0];
    if p.zone_u > 0 && p.zone_u < u32::MAX {
        start.push(p.zone_u);
    }
    if p.flags & FLAG_FRICTION != 0 {
        for psi in reversals(p) {
            let u = (psi * 4294967296.0).round();
            if u > 0.0 && u < 4294967296.0 {
                start.push(u as u32);
            }
        }
    }
    start.sort_unstable();
    start.dedup();
    if start.len() < 2 {
        start.push(1 << 31);
    }
    assert!(
        start.len() <= MAX_SEG,
        "{} cuts per mesh cycle; at most {MAX_SEG} supported",
        start.len()
    );
    let regime = (0..start.len())
        .map(|k| {
            let end = if k + 1 < start.len() {
                start[k + 1] as f64
            } else {
                4294967296.0
            };
            regime_at(p, 0.5 * (start[k] as f64 + end) * PHASE_SCALE)
        })
        .collect();
    Cuts { start, regime }
}

// Here rather than in model::params, which then needs nothing of stepping:
// the schedule is the cuts', the Speed only carries it.
impl<R: Real> Speed<R> {
    /// The mesh-locked schedule for these cuts: segment k of phase length
    /// L_k gets n_k = ceil(L_k / ℓ) equal steps, ℓ = I / substeps the
    /// sample-locked substep's advance, so no step is longer than one
    /// (integer arithmetic: the same n_k in every precision).
    pub fn with_cuts(mut self, cuts: &Cuts, substeps: u32) -> Self {
        let n = cuts.start.len();
        assert!(
            (2..=MAX_SEG).contains(&n),
            "{n} cuts per mesh cycle (2..={MAX_SEG} supported)"
        );
        let ell = self.inc_whole.max(1) as u64;
        self.n_seg = n as u32;
        for k in 0..n {
            let end = if k + 1 < n {
                cuts.start[k + 1] as u64
            } else {
                1u64 << 32
            };
            let len = end - cuts.start[k] as u64;
            self.seg_start[k] = cuts.start[k];
            self.seg_steps[k] = (len * substeps as u64).div_ceil(ell).max(1) as u32;
            self.seg_regime[k] = cuts.regime[k];
        }
        self
    }
}
