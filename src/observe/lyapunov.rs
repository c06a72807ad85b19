//! The largest Lyapunov exponent (MODEL.md §10) by two trajectories: a
//! shadow of the instance, offset by d0 in DTE at the start of the
//! averaging window, stepped with the same phases and steps, renormalised
//! back to length d0 at cycle starts; CPU twin of
//! shaders/observe/lyapunov.wgsl. The steppers carry the shadow (they
//! know where their cycle starts fall); this module is its arithmetic.
//!
//! Not the tangent-linear equations: the right-hand side jumps (the
//! damping force arrives at once on contact, the zones switch), and an RK4
//! of the variational equations would miss the saltation at each jump; a
//! second trajectory crosses the jumps as the first one does.

use crate::model::{Params, Real};

/// d0 when `[diagnostics] lyapunov_offset` is not given (m). Two limits:
/// the rounding of the deviation state (e is the DTE's deviation from
/// static equilibrium, ~1e-6 to 1e-5 m, rounded to ~1e-13–1e-12 m in f32
/// and ~2e-22 m in f64), which the offset must stay far above after a
/// cycle's contraction (e^-5 per cycle at 1000 rpm in contact), and, with
/// contact stepped across, the jumps of the right-hand side: a fixed step
/// whose stages straddle the contact threshold differently for the
/// instance and its shadow moves them apart by far more than d0, at a rate
/// proportional to d0. Measured with contact stepped on DNF 700–6011 rpm
/// (README): in f32, 1e-10 is off by up to 8% (rounding), 1e-8 by up to 92%
/// at impacting points (straddled jumps), 1e-9 within 0.2% where the flanks
/// stay in contact. With contact located the second limit is gone (each
/// trajectory crosses where it does) and only rounding is left: at the
/// impacting orbits of the MWF 0.25 Pa s down sweep (1500–2020 rpm, CPU f32
/// twin and GPU f32 against f64) 1e-8 is within 3.1% of f64, 1e-9 within
/// 11% (1500 rpm, the slowest contraction), 1e-10 off by up to 130% (a
/// leg rounds e to 1e-12 m, 1% of it); f64 agrees from 1e-9 to 1e-12 to
/// 0.1 1/s.
pub const OFFSET_F32: f64 = 1e-9;
pub const OFFSET_F32_LOCATED: f64 = 1e-8;
pub const OFFSET_F64: f64 = 1e-11;

/// The offset as both backends use it: rounded to f32 (the kernel reads it
/// from a u32 of its uniform).
pub fn offset_bits(d0: f64) -> u32 {
    (d0 as f32).to_bits()
}

pub fn lyap_offset<R: Real>(bits: u32) -> R {
    R::c(f32::from_bits(bits) as f64)
}

/// 1 / ω_n = sqrt(m_e / k_m), k_m = ε k_pair (the mean of the rectangular
/// wave, ε = 1 + the double zone's share of a cycle).
pub fn inv_omega_n<R: Real>(p: &Params<R>) -> R {
    let eps = R::one() + R::c(p.zone_u as f64 * crate::model::physics::PHASE_SCALE);
    R::one() / (p.k_pair * eps * p.inv_me).sqrt()
}

/// The shadow: its state, DTE'' there when known (a stepper's first
/// stage), Σ ln(|δ|/d0) so far, the offset and 1/ω_n.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Shadow<R> {
    pub e: R,
    pub v: R,
    pub a: Option<R>,
    /// the contact region at (e, v), valid with `a`
    pub region: u32,
    pub sum: R,
    pub d0: R,
    pub inv_wn: R,
}

/// A shadow of (e, v) offset by d0 in DTE.
pub fn shadow_start<R: Real>(p: &Params<R>, d0: R, e: R, v: R) -> Shadow<R> {
    Shadow {
        e: e + d0,
        v,
        a: None,
        region: 0,
        sum: R::zero(),
        d0,
        inv_wn: inv_omega_n(p),
    }
}

/// ln(x) as both backends take it: through f32, whose log is the one WGSL
/// has at both precisions (lavapipe's f64 transcendentals are not usable,
/// GPU-NOTES.md). Each term is off by ~1e-7 absolute, random from term to
/// term: far below the exponent's own spread over a finite window.
pub fn ln_ratio<R: Real>(x: R) -> R {
    R::c((x.f64() as f32).ln() as f64)
}

/// |δ| / d0, δ = (Δe, Δv / ω_n) from the instance at (e, v).
fn stretch<R: Real>(sh: &Shadow<R>, e: R, v: R) -> (R, R, R) {
    let de = sh.e - e;
    let dv = sh.v - v;
    let dw = dv * sh.inv_wn;
    ((de * de + dw * dw).sqrt() / sh.d0, de, dv)
}

/// At a cycle start: the stretch into the sum, the shadow pulled back to
/// distance d0 along δ (its DTE'' must be evaluated anew).
pub fn shadow_renormalize<R: Real>(sh: &mut Shadow<R>, e: R, v: R) {
    let (r, de, dv) = stretch(sh, e, v);
    sh.sum = sh.sum + ln_ratio(r);
    let s = R::one() / r;
    sh.e = e + de * s;
    sh.v = v + dv * s;
    sh.a = None;
}

/// Σ ln(|δ|/d0) at the window's end: the renormalisations and the last
/// partial cycle.
pub fn shadow_finish<R: Real>(sh: &Shadow<R>, e: R, v: R) -> R {
    sh.sum + ln_ratio(stretch(sh, e, v).0)
}

/// Above this exponent (1/s) a motion without a period is `chaotic`.
/// Measured with contact located on the chaos map
/// (configs/chaos_viscosity_speed.toml, 12,600 rows, CPU f64): periodic
/// rows reach at most +21 1/s (orbits near a bifurcation, a multiplier
/// near 1); of the 466 without a period, 37 contract (long periods, slow
/// settling), 15 lie in 0 … 100 and 392 above 200 (up to +1900), with the
/// thinnest stretch between +50 and +150 (12 rows). With contact stepped
/// the same map had its periodic rows below +65 and a gap from +60 to
/// +149, which this threshold was first set in.
pub const CHAOS_THRESHOLD: f64 = 100.0;

/// The `motion` column: `period-N` where the section found a period, else
/// `chaotic` where the exponent is above `CHAOS_THRESHOLD`, else
/// `aperiodic` (quasi-periodic, a period longer than the ring can show, or
/// not settled).
pub fn motion(period: u32, exponent: Option<f64>) -> String {
    if period > 0 {
        format!("period-{period}")
    } else if exponent.is_some_and(|x| x > CHAOS_THRESHOLD) {
        "chaotic".to_string()
    } else {
        "aperiodic".to_string()
    }
}
