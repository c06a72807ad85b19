//! Contact events located inside every RK4 step (MODEL.md §11), CPU twin of
//! shaders/stepping/events.wgsl.
//!
//! The cuts of `cuts` are the jumps of the right-hand side in time; the
//! contact region (drive flank, apart, back flank) jumps with the state. A
//! step whose stages sit in two regions blends two vector fields and is
//! first-order accurate only, which is enough for RMS values but not for
//! the kind of motion: under `contact_events = "located"` every stage of a
//! step is evaluated in the region the trajectory is in (its smooth
//! extension where a stage pokes across the boundary), and when the step's
//! cubic Hermite leaves the region — at its end, or in a graze that goes
//! out and back in between — the crossing θ* is found on that cubic, the
//! step is redone to θ* in the old region and continued from there in the
//! region entered. A stage that strays across the boundary while the
//! Hermite does not is no crossing: the forced region's field is smooth
//! there, and the step is RK4-accurate.
//!
//! A trajectory takes a step in *legs*, one RK4 evaluation each (`Traj`,
//! `leg`): a trial to the step's end, or a redo to a crossing. The GPU
//! runs one leg per loop iteration, so lanes that cross do their extra
//! legs while the others go on stepping, instead of every lane of a SIMD
//! group waiting for the slowest (integrate.wgsl). At most `CROSSING_CAP`
//! crossings are handled in one step; a step that needs more is finished
//! stepped (each stage's region from its state) and counted.
//!
//! Phases are integers: a crossing is rounded down to a whole unit of the
//! u32 phase (2^-32 of a cycle), so both backends split a step at the same
//! place, and a leg's length in seconds follows from its phase length.

use crate::model::physics::{
    CONTACT_APART, CONTACT_BACK, CONTACT_DRIVE, FILM_FORCED, FLAG_FILM, FLAG_FILMS_BOTH, Forces,
    Mesh, Regime, contact_state, forces_in, mesh_at, phase_real,
};
use crate::model::{Params, Real};

use super::cuts::{REGIME_DOUBLE, REGIME_SIGN_NEW_SHIFT, REGIME_SIGN_OLD_SHIFT};

/// `[simulation] contact_events`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum ContactEvents {
    /// the region of every stage from its own state (the paper's scheme,
    /// and the engine's before events were located)
    Stepped,
    /// crossings found inside each step and stepped to
    Located,
}

impl ContactEvents {
    pub fn name(self) -> &'static str {
        match self {
            ContactEvents::Stepped => "stepped",
            ContactEvents::Located => "located",
        }
    }
}

/// A leg's stages take their region from their own states (stepped).
pub const REGION_FROM_STATE: u32 = 3;
/// Region bits above the contact (bits 0-1): the drive flank's film
/// saturated at h_min, the back flank's (`films = "both"`). The saturation
/// makes the film force a kink, not a jump (MODEL.md §11), but a sharp one:
/// the squeeze force's slope in the gap, 1.5/h_min of it, vanishes at once,
/// and RK4 across it is second-order. Measured at 4 substeps against RK45
/// (MWF 3989 rpm 0.25 Pa s): ODTE off by 2.8e-4 with the kink stepped
/// across, 1e-6 located.
pub const REGION_SAT_DRIVE: u32 = 4;
pub const REGION_SAT_BACK: u32 = 8;

/// Crossings located in one step before the rest of it is stepped. An
/// impact is four boundaries (the film saturates, the flanks touch, part,
/// the film lets go), two of them often in one step; more than four inside
/// one step (at most 1e-5 s) is a chatter of impacts. A cap keeps the loop
/// bounded (the software driver's loop cap) and the steps that reach it are
/// counted in the run's manifest.
pub const CROSSING_CAP: u32 = 4;

/// Legs one step can take: a trial and a redo per crossing, and the last
/// trial.
pub const LEGS_PER_STEP: u32 = 1 + 2 * CROSSING_CAP;

/// Iterations of the crossing's refinement at most, f32 and f64 (each one
/// an early-exit block: the GPU's are unrolled, not a loop counted against
/// the software driver's loop cap). The refinement works on a bracket where
/// the guard is monotone (`first_exit`) from a start on the quadratic
/// Taylor polynomial at one of its ends (`refine_start`), by safeguarded
/// Newton to G's rounding. Measured on 100,000 synthetic cubics of each
/// kind (`decelerating_crossings_meet_their_bound`): crossings approached
/// while decelerating into the bound (G' → 0 at the bracket's end: the
/// film's approach to the saturation band) take at most 4 (f32) and 5
/// (f64) iterations; any crossing (transversal, grazes, re-exits through
/// the bound just crossed) at most 8 and 10. The caps leave a margin above
/// that. Before, 3 and 4 fixed Newton iterations from the regula-falsi
/// point of [0, hi] missed the bound of 88% (f32) and 84% (f64) of the
/// decelerating cubics by more than 1e-12 m, by up to 1.8e-8 and 2.8e-9 m.
pub const CROSSING_ITERATIONS: [u32; 2] = [12, 16];

/// A θ beyond any step: no crossing.
pub const NO_CROSSING: f64 = 2.0;

/// G(θ) = g0 + θ (d1 + θ (d2 + θ d3)) and its derivative.
fn guard_at<R: Real>(g: &Guard<R>, th: R) -> (R, R) {
    let two = R::c(2.0);
    let three = R::c(3.0);
    (
        g.g0 + th * (g.d1 + th * (g.d2 + th * g.d3)),
        g.d1 + th * (two * g.d2 + three * g.d3 * th),
    )
}

/// The boundary a trajectory leaves its region by, on a step's Hermite
/// cubic: G(θ) = s (e(θ) − e_b), positive inside, s = +1 for the lower
/// bound, −1 for the upper, the bound moved out to the start where the
/// start lies a rounding beyond it (a trajectory just entered from there
/// counts as inside). The exit is the one root of G in [`lo`, `hi`], where
/// G is monotone: `hi` the first θ found outside, `lo` the last critical
/// point of the cubic before it (or 0). `tol`: G's rounding, the residual
/// at which the root is found.
#[derive(Clone, Copy, Debug)]
pub struct Guard<R> {
    pub g0: R,
    pub d1: R,
    pub d2: R,
    pub d3: R,
    pub lo: R,
    pub hi: R,
    pub tol: R,
}

/// A bound that is never crossed.
pub const NO_BOUND: f64 = 1e30;

/// The roots of the cubic's derivative 3 c3 θ² + 2 c2 θ + c1 (the rate on
/// the Hermite, times h): its critical points, `NO_CROSSING` for a root
/// that is missing; `real`: the discriminant is not negative.
#[derive(Clone, Copy, Debug)]
pub struct Critical<R> {
    pub t1: R,
    pub t2: R,
    pub real: bool,
}

pub fn critical_points<R: Real>(c1: R, c2: R, c3: R) -> Critical<R> {
    let zero = R::zero();
    let one = R::one();
    let none = R::c(NO_CROSSING);
    let qa = R::c(3.0) * c3;
    let qb = R::c(2.0) * c2;
    let disc = qb * qb - R::c(4.0) * qa * c1;
    let sq = disc.max(zero).sqrt();
    let qq = -R::c(0.5) * (qb + if qb >= zero { sq } else { -sq });
    // qq / qa and c1 / qq from one division (a zero stands in by 1, its
    // root is then none or at 0)
    let qa1 = if qa != zero { qa } else { one };
    let qq1 = if qq != zero { qq } else { one };
    let rr = one / (qa1 * qq1);
    Critical {
        t1: if qa != zero { qq * qq1 * rr } else { none },
        t2: if qq != zero { c1 * qa1 * rr } else { none },
        real: disc >= zero,
    }
}

/// Where the cubic e0 + c1 θ + c2 θ² + c3 θ³ first leaves the interval
/// [lo, up] on θ in [0, 1]: the guard of the bound it leaves by (`hi` =
/// `NO_CROSSING` when it stays) and whether that is the lower one. The
/// first point outside among θ = 1 and the cubic's critical points in
/// (0, 1) brackets the first exit alone: before it the cubic is inside at
/// every extremum, so it cannot go out and back in; and it leaves by the
/// bound that point lies beyond (leaving by the other one, it would have to
/// turn back at an extremum outside first). Between the last critical
/// point before it (inside) and it, the cubic is monotone: the exit's
/// bracket. A start on the bound (G(0) = 0, the bound moved out to it)
/// heading in turns at an extremum inside before it can leave, so the
/// bracket starts there and its root is the exit, not the start; heading
/// out, the bracket starts at 0 with G(0) = 0, a crossing at the start.
pub fn first_exit<R: Real>(lo: R, up: R, e0: R, c1: R, c2: R, c3: R) -> (Guard<R>, bool) {
    let zero = R::zero();
    let one = R::one();
    let none = R::c(NO_CROSSING);
    let lo = lo.min(e0);
    let up = up.max(e0);
    let at = |t: R| e0 + t * (c1 + t * (c2 + t * c3));
    let cr = critical_points(c1, c2, c3);
    let (t1, t2, disc_ok) = (cr.t1, cr.t2, cr.real);
    let mut hi = none;
    let mut below = false;
    let e1 = at(one);
    if e1 < lo || e1 > up {
        hi = one;
        below = e1 < lo;
    }
    let crit = [t1, t2].map(|t| disc_ok && t > zero && t < one);
    for (t, c) in [t1, t2].into_iter().zip(crit) {
        let e = at(t);
        if c && (e < lo || e > up) && t < hi {
            hi = t;
            below = e < lo;
        }
    }
    // the last critical point before the first one outside: inside
    let mut a = zero;
    for (t, c) in [t1, t2].into_iter().zip(crit) {
        if c && t < hi && t > a {
            a = t;
        }
    }
    let (s, eb) = if below { (one, lo) } else { (-one, up) };
    let (g0, d1, d2, d3) = (s * (e0 - eb), s * c1, s * c2, s * c3);
    let tol = R::epsilon() * (g0.abs() + d1.abs() + d2.abs() + d3.abs());
    let g = Guard {
        g0,
        d1,
        d2,
        d3,
        lo: a,
        hi,
        tol,
    };
    (g, below)
}

/// The root of a guard in its bracket (`hi` ≤ 1): Newton from the
/// regula-falsi point of [lo, hi], kept inside the bracket by bisection,
/// until |G| is at its rounding (`tol`) or the bracket at θ's.
pub fn exit_refine<R: Real>(g: &Guard<R>) -> R {
    exit_refine_counted(g).0
}

/// `exit_refine` and the iterations it took.
pub fn exit_refine_counted<R: Real>(g: &Guard<R>) -> (R, u32) {
    // G(lo) at its rounding: the root is the bracket's start (a start on
    // the bound heading out), which Newton would overshoot
    let at_lo = guard_at(g, g.lo).0 <= g.tol;
    let mut x = Refine {
        th: if at_lo { g.lo } else { refine_start(g) },
        lo: g.lo,
        hi: g.hi,
        done: at_lo,
    };
    let mut n = 0;
    for _ in 0..CROSSING_ITERATIONS[R::WIDE as usize] {
        if x.done {
            break;
        }
        x = newton_step(x, g);
        n += 1;
    }
    (x.th, n)
}

/// The root nearest t of G's quadratic Taylor polynomial at t, an end of
/// the bracket, where G decreases (G' = d ≤ 0): g + d δ + q δ²/2 = 0,
/// δ = 2 g / (√(d² − 2 q g) − d), the form without cancellation, which is
/// also the root on the bracket's side of t (δ > 0 from the lower end,
/// where g > 0; δ < 0 from the upper). A negative radicand is clipped at
/// 0: twice Newton's step.
fn taylor_root<R: Real>(g: &Guard<R>, t: R) -> R {
    let two = R::c(2.0);
    let (v, d) = guard_at(g, t);
    let q = two * g.d2 + R::c(6.0) * g.d3 * t;
    let disc = d * d - two * q * v;
    t + two * v / (disc.max(R::zero()).sqrt() - d)
}

/// Where the refinement starts: of the roots of G's quadratic Taylor
/// polynomials at the bracket's ends, the one inside it with the smaller
/// |G|, else the regula-falsi point. At a transversal crossing that is
/// Newton from an end with a curvature term; where an end is the cubic's
/// extremum (G' = 0: a crossing approached while decelerating, a re-exit
/// soon after a turn inside) and the root is nearly double, it is the root
/// to the cubic term, where Newton and bisection would first halve the
/// bracket a dozen times.
fn refine_start<R: Real>(g: &Guard<R>) -> R {
    let (g_lo, _) = guard_at(g, g.lo);
    let (g_hi, _) = guard_at(g, g.hi);
    let ta = taylor_root(g, g.hi);
    let tb = taylor_root(g, g.lo);
    let (oka, okb) = (ta > g.lo && ta < g.hi, tb > g.lo && tb < g.hi);
    let (va, vb) = (guard_at(g, ta).0.abs(), guard_at(g, tb).0.abs());
    if oka && (!okb || va <= vb) {
        ta
    } else if okb {
        tb
    } else {
        // G(lo) >= 0 > G(hi)
        g.lo + (g.hi - g.lo) * (g_lo / (g_lo - g_hi))
    }
}

/// A refinement's iterate, its bracket, and whether it has converged.
#[derive(Clone, Copy, Debug)]
pub struct Refine<R> {
    pub th: R,
    pub lo: R,
    pub hi: R,
    pub done: bool,
}

/// One safeguarded Newton iteration: converged where |G(θ)| is at its
/// rounding; else the bracket shrinks to θ's side, and a Newton point
/// outside it is replaced by the bisection; converged too when the bracket
/// is at θ's rounding.
fn newton_step<R: Real>(x: Refine<R>, g: &Guard<R>) -> Refine<R> {
    let (v, dv) = guard_at(g, x.th);
    if v.abs() <= g.tol {
        return Refine { done: true, ..x };
    }
    let (lo, hi) = if v > R::zero() {
        (x.th, x.hi)
    } else {
        (x.lo, x.th)
    };
    let n = x.th - v / dv;
    let th = if n > lo && n < hi {
        n
    } else {
        R::c(0.5) * (lo + hi)
    };
    Refine {
        th,
        lo,
        hi,
        done: hi - lo <= R::c(2.0) * R::epsilon() * hi,
    }
}

/// The first θ in [0, 1] at which the cubic goes past the boundary e = eb
/// from the side s (+1: the inside is e ≥ eb), or `NO_CROSSING`.
pub fn exit_time<R: Real>(s: R, eb: R, e0: R, c1: R, c2: R, c3: R) -> R {
    let far = R::c(NO_BOUND);
    let (lo, up) = if s > R::zero() { (eb, far) } else { (-far, eb) };
    let (g, _) = first_exit(lo, up, e0, c1, c2, c3);
    if g.hi > R::one() {
        g.hi
    } else {
        exit_refine(&g)
    }
}

/// The region of a state: its contact and, with a film, the flanks whose
/// film is saturated (the gap below h_min).
pub fn region_of<R: Real>(p: &Params<R>, e: R) -> u32 {
    let c = contact_state(p, e);
    if c != CONTACT_APART || p.flags & FLAG_FILM == 0 {
        return c;
    }
    let mut r = c;
    if -(e + p.delta_s) < p.h_min {
        r |= REGION_SAT_DRIVE;
    }
    if p.flags & FLAG_FILMS_BOTH != 0 && e + p.delta_s + R::c(2.0) * p.b < p.h_min {
        r |= REGION_SAT_BACK;
    }
    r
}

/// Region r as an interval of e: its lower and upper bounds and the regions
/// beyond them (`NO_BOUND` where it has none).
pub fn bounds<R: Real>(p: &Params<R>, r: u32) -> [(R, u32); 2] {
    let two = R::c(2.0);
    let far = R::c(NO_BOUND);
    let film = p.flags & FLAG_FILM != 0;
    let both = film && p.flags & FLAG_FILMS_BOTH != 0;
    // the drive flank touches at DTE = b (e = -delta_s), the back flank at
    // DTE = -b; the films saturate h_min before each
    let drive = -p.delta_s;
    let back = -p.delta_s - two * p.b;
    let sat_d = drive - p.h_min;
    let sat_b = back + p.h_min;
    let sd = if film { REGION_SAT_DRIVE } else { 0 };
    let sb = if both { REGION_SAT_BACK } else { 0 };
    if r == CONTACT_DRIVE {
        [(drive, CONTACT_APART | sd), (far, r)]
    } else if r == CONTACT_BACK {
        [(-far, r), (back, CONTACT_APART | sb)]
    } else if r & REGION_SAT_DRIVE != 0 {
        [(sat_d, CONTACT_APART), (drive, CONTACT_DRIVE)]
    } else if r & REGION_SAT_BACK != 0 {
        [(back, CONTACT_BACK), (sat_b, CONTACT_APART)]
    } else {
        [
            if both {
                (sat_b, CONTACT_APART | REGION_SAT_BACK)
            } else {
                (back, CONTACT_BACK)
            },
            if film {
                (sat_d, CONTACT_APART | REGION_SAT_DRIVE)
            } else {
                (drive, CONTACT_DRIVE)
            },
        ]
    }
}

/// The first crossing out of region `r` on the Hermite of a step of length
/// h from (e0, v0) to (e1, v1): (θ*, the region entered), θ* =
/// `NO_CROSSING` when the step stays in r.
#[allow(clippy::too_many_arguments)]
pub fn crossing<R: Real>(p: &Params<R>, r: u32, e0: R, v0: R, e1: R, v1: R, h: R) -> (R, u32) {
    let two = R::c(2.0);
    let three = R::c(3.0);
    let de = e1 - e0;
    let c1 = h * v0;
    let c2 = three * de - h * (two * v0 + v1);
    let c3 = h * (v0 + v1) - two * de;
    let [lower, upper] = bounds(p, r);
    // the cubic lies within the hull of its Bernstein control points e0,
    // e0 + h v0 / 3, e1 − h v1 / 3, e1: inside both bounds, it crosses
    // neither, and most legs stop here, before the square root and the
    // divisions that find its extrema
    let third = R::one() / three;
    let (p1, p2) = (e0 + h * v0 * third, e1 - h * v1 * third);
    let hull_lo = e0.min(e1).min(p1.min(p2));
    let hull_up = e0.max(e1).max(p1.max(p2));
    if hull_lo > lower.0 && hull_up < upper.0 {
        return (R::c(NO_CROSSING), r);
    }
    let (g, below) = first_exit(lower.0, upper.0, e0, c1, c2, c3);
    let entered = if below { lower.1 } else { upper.1 };
    if g.hi > R::one() {
        (g.hi, entered)
    } else {
        (exit_refine(&g), entered)
    }
}

/// The phase unit where a crossing θ* of a leg of `len` units lies,
/// counted from the leg's start (rounded down, at most `len`).
pub fn crossing_unit<R: Real>(th: R, len: u32) -> u32 {
    let x = (th * R::c(len as f64)).floor();
    x.to_u32().unwrap_or(0).min(len)
}

/// The step a trajectory is in: where it starts and how long it is, in
/// phase units and seconds, and the regime its stages see. Shared by an
/// instance and its Lyapunov shadow (their steps end at the same phases).
#[derive(Clone, Copy, Debug)]
pub struct Frame<R> {
    /// phase at the step's start
    pub b: u32,
    /// its phase length
    pub adv: u32,
    /// its length (s)
    pub h: R,
    pub omega: R,
    /// mesh-locked: zone and friction signs from the segment's regime
    /// bits; sample-locked: the zone from each stage's phase, the friction
    /// sign from its sliding velocity
    pub mesh_locked: bool,
    /// mesh-locked: the segment's regime bits
    pub flags: u32,
    /// mesh-locked: the regime the step's end forces are taken in (the next
    /// segment's at a step that ends on a cut)
    pub end_flags: u32,
    /// the shortest sub-leg of the film's near zone, in phase units: a
    /// sample's advance over `FILM_LEGS_PER_SAMPLE` (`film_leg_end`)
    pub sub_min: u32,
}

/// The regime of segment `flags` in the contact region `contact` (twin of
/// `mesh_locked::segment_regime`, whose contact comes from the state).
pub fn segment_regime_in<R: Real>(flags: u32, contact: u32) -> Regime<R> {
    let sign = |shift: u32| R::c(((flags >> shift) & 3) as f64 - 1.0);
    Regime {
        contact,
        double: flags & REGIME_DOUBLE != 0,
        locked: true,
        sign_new: sign(REGIME_SIGN_NEW_SHIFT),
        sign_old: sign(REGIME_SIGN_OLD_SHIFT),
        film: 0,
    }
}

/// The regime of a stage at phase `psi` with state e: the frame's (or
/// segment `flags`') zone and signs, the region given or, for
/// `REGION_FROM_STATE`, the state's.
pub fn stage_regime<R: Real>(
    p: &Params<R>,
    fr: &Frame<R>,
    flags: u32,
    psi: u32,
    region: u32,
    e: R,
) -> Regime<R> {
    let (contact, film) = if region == REGION_FROM_STATE {
        (contact_state(p, e), 0)
    } else {
        (region & 3, FILM_FORCED | ((region >> 1) & 6))
    };
    let mut reg = if fr.mesh_locked {
        segment_regime_in(flags, contact)
    } else {
        Regime {
            contact,
            double: psi < p.zone_u,
            locked: false,
            sign_new: R::zero(),
            sign_old: R::zero(),
            film: 0,
        }
    };
    reg.film = film;
    reg
}

/// Forces at a state of a step in a region (`REGION_FROM_STATE`: the
/// state's), the pairs at the state's phase given.
#[allow(clippy::too_many_arguments)]
pub fn forces_region<R: Real>(
    p: &Params<R>,
    fr: &Frame<R>,
    flags: u32,
    psi: u32,
    mesh: &Mesh<R>,
    region: u32,
    e: R,
    v: R,
) -> Forces<R> {
    forces_in(p, &stage_regime(p, fr, flags, psi, region, e), mesh, e, v)
}

/// One RK4 step of length h from (e, v), DTE'' a there, its middle and end
/// at phases pm and pe (pairs m_half, m_end), every stage in `region`.
#[allow(clippy::too_many_arguments)]
pub fn rk4_leg<R: Real>(
    p: &Params<R>,
    fr: &Frame<R>,
    pm: u32,
    pe: u32,
    m_half: &Mesh<R>,
    m_end: &Mesh<R>,
    h: R,
    e: R,
    v: R,
    a: R,
    region: u32,
) -> (R, R) {
    let half = R::c(0.5) * h;
    let sixth = h / R::c(6.0);
    let two = R::c(2.0);
    let rhs = |psi: u32, m: &Mesh<R>, e: R, v: R| {
        (
            v,
            forces_region(p, fr, fr.flags, psi, m, region, e, v).accel,
        )
    };
    let (k1e, k1v) = (v, a);
    let (k2e, k2v) = rhs(pm, m_half, e + half * k1e, v + half * k1v);
    let (k3e, k3v) = rhs(pm, m_half, e + half * k2e, v + half * k2v);
    let (k4e, k4v) = rhs(pe, m_end, e + h * k3e, v + h * k3v);
    (
        e + sixth * (k1e + two * k2e + two * k3e + k4e),
        v + sixth * (k1v + two * k2v + two * k3v + k4v),
    )
}

/// `Traj::next`'s bit that marks a leg to come at a crossing found: a redo
/// to it, or, where it lies at the leg's start, the region's switch in
/// place.
pub const PENDING: u32 = 1 << 16;

/// The film's force grows like h^-3/2 toward saturation (MODEL.md §5): in
/// the gap's last micrometres it changes on the length h_min, crossed in
/// h_min/|DTE'| ≈ 2 µs at an impact (1 m/s), no longer than a step (8
/// substeps: 1.25 µs). A trial leg in the film's near zone therefore ends
/// where the trajectory has travelled at most this fraction of the gap at
/// its start (a sub-leg), the rest of the step taken by the next legs.
/// Measured on MWF 0.25 Pa s's period-1 orbit at 1250–1290 rpm (the upper
/// branch's period doubling): without sub-legs |μ1| at 8 substeps jittered
/// by ±0.07 from speed to speed (its map's error, 4.4e-10 m, falls as h⁴
/// only from 256 substeps; at 8 substeps the Jacobian's e-entry is off by
/// 3e-6, 3e-4, 3e-2 and 0.4 at h_min 8, 4, 2 and 1 µm: the film's length
/// scale, unresolved). With sub-legs, |μ1| at 4 and 8 substeps is within
/// 2e-4 (fraction 0.1), 1.3e-3 (0.15), 5.8e-3 (0.2) and 1.2e-2 (0.3) of 32
/// substeps'; the legs they add cost throughput where the flanks impact
/// (README, Speed).
pub const FILM_LEG_FRACTION: f64 = 0.15;

/// The sub-legs of the film's near zone take at least 1/this of a sample
/// interval (dt/64: 0.16 µs at dt = 1e-5, resolving 0.15 of a gap of 1
/// µm at 1 m/s), so a sample interval holds at most this many of them, a
/// bound on the GPU's loop count (`gpu::shader::loop_iterations_per_sample`).
pub const FILM_LEGS_PER_SAMPLE: u32 = 64;

/// Where a located trial leg from the trajectory's state ends: the step's
/// end, or, in the film's near zone (apart, a film acting on a flank whose
/// film is not saturated), a sub-leg's end: where it has gone
/// `FILM_LEG_FRACTION` of the gap at the rate it starts with, at least
/// `Frame::sub_min` phase units on. In phase units (rounded down, as a
/// crossing's, at least one on) and in seconds (not rounded: the legs'
/// times are smooth in the state, so is the map).
pub fn film_leg_end<R: Real>(p: &Params<R>, fr: &Frame<R>, t: &Traj<R>) -> (u32, R) {
    let r = t.region;
    let film = p.flags & FLAG_FILM != 0 && r & 3 == CONTACT_APART;
    let drive = film && r & REGION_SAT_DRIVE == 0;
    let back = film && p.flags & FLAG_FILMS_BOTH != 0 && r & REGION_SAT_BACK == 0;
    let far = R::c(NO_BOUND);
    let x_drive = if drive { -(t.e + p.delta_s) } else { far };
    let x_back = if back {
        t.e + p.delta_s + R::c(2.0) * p.b
    } else {
        far
    };
    if !(drive || back) {
        return (fr.adv, fr.h);
    }
    let x = x_drive.min(x_back).max(p.h_min);
    let per_unit = fr.h / R::c(fr.adv as f64);
    // (a rate at rest: any length, the step's end)
    let len = (R::c(FILM_LEG_FRACTION) * x / t.v.abs().max(R::c(1e-30)))
        .max(R::c(fr.sub_min as f64) * per_unit);
    let tau1 = t.tau + len;
    if !(tau1 < fr.h) {
        return (fr.adv, fr.h);
    }
    let q1 = (tau1 / per_unit).floor().to_u32().unwrap_or(0).max(t.q + 1);
    if q1 >= fr.adv {
        return (fr.adv, fr.h);
    }
    (q1, tau1)
}

/// A trajectory (an instance or its shadow) on its way through a step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Traj<R> {
    pub e: R,
    pub v: R,
    /// DTE'' at (e, v) in `region`: the next leg's first stage
    pub a: R,
    /// the contact region every stage of its legs is evaluated in
    pub region: u32,
    /// the step done: in phase units (where the mesh is, which leg holds
    /// a sample) and in seconds (the legs' lengths: a crossing's time is
    /// not rounded to a phase unit, so the map stays smooth in the state;
    /// rounded, every crossing would shift the orbit by ~1e-14 m, above
    /// f64's period floor)
    pub q: u32,
    pub tau: R,
    /// with `PENDING` in `next`: the next leg goes to `tgt` (≥ q) at
    /// `tgt_tau` s and enters region `next` there; `tgt` = q: a switch in
    /// place
    pub tgt: u32,
    pub tgt_tau: R,
    pub next: u32,
    /// crossings handled in this step
    pub n: u32,
}

impl<R: Real> Traj<R> {
    /// At a step's start.
    pub fn begin_step(&mut self) {
        self.q = 0;
        self.tau = R::zero();
        self.tgt = 0;
        self.tgt_tau = R::zero();
        self.next = 0;
        self.n = 0;
    }

    pub fn step_done(&self, adv: u32) -> bool {
        self.q == adv
    }
}

/// What one leg did: the state it was accepted from and to (phase units
/// of the step, q0..q1, its start in seconds and its length h, for the
/// Hermite of the samples inside it), and the forces at its end; not
/// accepted: a crossing was found (the step goes on with a redo), or the
/// region was switched in place (the trajectory did not move).
#[derive(Clone, Copy, Debug)]
pub struct LegOut<R> {
    pub accepted: bool,
    pub q0: u32,
    pub q1: u32,
    pub e0: R,
    pub v0: R,
    pub tau0: R,
    pub h: R,
    pub f: Forces<R>,
    /// a step that reached `CROSSING_CAP` and was finished stepped
    pub capped: bool,
    /// accepted with no time (h ≤ 0): never, and counted to show it
    pub zero_time: bool,
}

/// What a run counts of its legs, for a reader to trust its scheme: the
/// steps that met more crossings than `CROSSING_CAP` (finished stepped,
/// first-order there) and the legs accepted with no time (a sample inside
/// one would divide by zero; none is made).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct LegCounts {
    pub capped_steps: u64,
    pub zero_time_legs: u64,
}

impl LegCounts {
    pub fn add(&mut self, lo: &LegOut<impl Real>) {
        self.capped_steps += lo.capped as u64;
        self.zero_time_legs += lo.zero_time as u64;
    }
}

impl std::ops::AddAssign for LegCounts {
    fn add_assign(&mut self, o: LegCounts) {
        self.capped_steps += o.capped_steps;
        self.zero_time_legs += o.zero_time_legs;
    }
}

/// Where in a leg a point `rel` phase units (and `frac` below one) after
/// its step's start lies, as θ of the leg's Hermite: from the phase for a
/// whole-step leg (the stepped scheme's, bit for bit), else from the time,
/// at most its end (a redo to a crossing inside a leg's first phase unit
/// lasts less than the unit: a sample in the unit past it reads the
/// crossing).
pub fn leg_theta<R: Real>(fr: &Frame<R>, lo: &LegOut<R>, rel: u32, frac: u32) -> R {
    let units = R::c(rel as f64) + R::c(frac as f64 * crate::model::physics::PHASE_SCALE);
    if lo.q0 == 0 && lo.q1 == fr.adv {
        units / R::c(fr.adv as f64)
    } else {
        ((units / R::c(fr.adv as f64) * fr.h - lo.tau0) / lo.h).min(R::one())
    }
}

/// One leg of the trajectory's step: a redo to the crossing found before
/// (or the switch of region there when it lay at the leg's start), or a
/// trial to the step's end. `located`: false takes the whole step in one
/// stepped leg.
pub fn leg<R: Real>(p: &Params<R>, fr: &Frame<R>, t: &mut Traj<R>, located: bool) -> LegOut<R> {
    let q0 = t.q;
    let redo = t.next & PENDING != 0;
    let stepped = !located || (!redo && t.n >= CROSSING_CAP);
    let tau0 = t.tau;
    let (q1, tau1) = if redo {
        (t.tgt, t.tgt_tau)
    } else if stepped {
        (fr.adv, fr.h)
    } else {
        film_leg_end(p, fr, t)
    };
    // a switch in place: the forces where the trajectory stands, in the
    // region entered (its mesh is the leg's end's, at q0)
    let switch = redo && q1 == q0;
    let region = if stepped { REGION_FROM_STATE } else { t.region };
    let pm = fr.b.wrapping_add(q0).wrapping_add((q1 - q0) >> 1);
    let pe = fr.b.wrapping_add(q1);
    let m_half = mesh_at(p, phase_real(pm), fr.omega);
    let m_end = mesh_at(p, phase_real(pe), fr.omega);
    // a whole step: fr.h - 0, the stepped scheme's length exactly
    let h = tau1 - tau0;
    let (e1, v1) = if switch {
        (t.e, t.v)
    } else {
        rk4_leg(p, fr, pm, pe, &m_half, &m_end, h, t.e, t.v, t.a, region)
    };
    let (mut th, mut entered) = (R::c(NO_CROSSING), t.region);
    if !stepped && !redo {
        (th, entered) = crossing(p, t.region, t.e, t.v, e1, v1, h);
    }
    let (e0, v0) = (t.e, t.v);
    let mut out = LegOut {
        accepted: !switch,
        q0,
        q1,
        e0,
        v0,
        tau0,
        h,
        f: Forces::default(),
        capped: located && stepped,
        zero_time: !switch && !(h > R::zero()),
    };
    // the region at the accepted end, and the regime bits there
    let (end_region, end_flags) = if redo {
        (t.next & !PENDING, fr.flags)
    } else if stepped {
        (region_of(p, e1), fr.end_flags)
    } else if !(th <= R::one()) {
        // no crossing (and a NaN θ, of a state gone non-finite, none: the
        // rule of both backends)
        (t.region, fr.end_flags)
    } else {
        t.n += 1;
        out.accepted = false;
        out.zero_time = false;
        t.next = entered | PENDING;
        let at = tau0 + th * h;
        if !(at > tau0) {
            // at the leg's very start (a start on the bound heading out):
            // no leg of no time, the region switches where it stands
            t.tgt = q0;
            t.tgt_tau = tau0;
            return out;
        }
        // within the leg's first phase unit the redo still ends a unit on
        // (its time is the crossing's); within the last the trial stands
        let qs = (q0 + crossing_unit(th, q1 - q0)).max(q0 + 1);
        if qs < q1 {
            t.tgt = qs;
            t.tgt_tau = at;
            return out;
        }
        // at the very end: the trial stands, the next region starts there
        t.next = 0;
        out.accepted = true;
        out.zero_time = !(h > R::zero());
        (entered, fr.end_flags)
    };
    let f = forces_region(p, fr, end_flags, pe, &m_end, end_region, e1, v1);
    t.e = e1;
    t.v = v1;
    t.a = f.accel;
    t.region = end_region;
    t.q = q1;
    t.tau = tau1;
    t.tgt = 0;
    t.next = 0;
    out.f = f;
    out
}

/// The earliest interior extremum of a step's Hermite at which it lies more
/// than `depth` past a boundary of region r (a graze: out and back in
/// within the step), as θ in (0, 1). For a solver that lands on its events
/// (`solver::rk45`): shortened to end there, its step ends past the
/// boundary, where an ordinary event is found.
#[allow(clippy::too_many_arguments)]
pub fn graze(
    p: &Params<f64>,
    r: u32,
    e0: f64,
    v0: f64,
    e1: f64,
    v1: f64,
    h: f64,
    depth: f64,
) -> Option<f64> {
    let de = e1 - e0;
    let c1 = h * v0;
    let c2 = 3.0 * de - h * (2.0 * v0 + v1);
    let c3 = h * (v0 + v1) - 2.0 * de;
    let drive = -p.delta_s;
    let back = -p.delta_s - 2.0 * p.b;
    let guards: &[(f64, f64)] = match r {
        CONTACT_DRIVE => &[(1.0, drive)],
        CONTACT_BACK => &[(-1.0, back)],
        _ => &[(-1.0, drive), (1.0, back)],
    };
    let (qa, qb) = (3.0 * c3, 2.0 * c2);
    let disc = qb * qb - 4.0 * qa * c1;
    if disc < 0.0 {
        return None;
    }
    let sq = disc.sqrt();
    let qq = -0.5 * (qb + if qb >= 0.0 { sq } else { -sq });
    let mut ts = vec![];
    if qa != 0.0 {
        ts.push(qq / qa);
    }
    if qq != 0.0 {
        ts.push(c1 / qq);
    }
    ts.retain(|t| *t > 0.0 && *t < 1.0);
    ts.sort_by(f64::total_cmp);
    ts.into_iter().find(|&t| {
        let e = e0 + t * (c1 + t * (c2 + t * c3));
        guards.iter().any(|&(s, eb)| s * (e - eb) < -depth)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cubic(e0: f64, v0: f64, e1: f64, v1: f64, h: f64) -> (f64, f64, f64) {
        let de = e1 - e0;
        (
            h * v0,
            3.0 * de - h * (2.0 * v0 + v1),
            h * (v0 + v1) - 2.0 * de,
        )
    }

    #[test]
    fn a_transversal_crossing_is_found_to_rounding() {
        // e(θ) = θ - 0.3 crosses 0 at 0.3 going up: from below (s = -1)
        let (c1, c2, c3) = cubic(-0.3, 1.0, 0.7, 1.0, 1.0);
        let th = exit_time(-1.0, 0.0, -0.3, c1, c2, c3);
        assert!((th - 0.3).abs() < 1e-15, "{th}");
        // staying below: none
        let (c1, c2, c3) = cubic(-0.3, 0.1, -0.2, 0.1, 1.0);
        assert_eq!(exit_time(-1.0, 0.0, -0.3, c1, c2, c3), NO_CROSSING);
    }

    #[test]
    fn a_graze_out_and_back_is_found() {
        // e(θ) = 1 - 8θ(1-θ)... as a Hermite: e0 = e1 = 1, rates -8 and +8
        let (c1, c2, c3) = cubic(1.0, -8.0, 1.0, 8.0, 1.0);
        let th = exit_time(1.0, 0.0, 1.0, c1, c2, c3);
        // the cubic 1 - 8θ + 8θ² has its first root at (1 - sqrt(1/2))/2
        let want = 0.5 * (1.0 - 0.5f64.sqrt());
        assert!((th - want).abs() < 1e-12, "{th} {want}");
    }

    #[test]
    fn a_re_exit_through_the_bound_just_crossed_is_found() {
        // entered at θ = 0 through the lower bound 0 (on it, or a rounding
        // outside), heading in, turning at θ = 1/3 and leaving by the same
        // bound at θ = 2/3: e = θ − 1.5 θ²
        for e0 in [0.0, -1e-15] {
            let (c1, c2, c3) = cubic(e0, 1.0, -0.5, -2.0, 1.0);
            let th = exit_time(1.0, 0.0, e0, c1, c2, c3);
            assert!((th - 2.0 / 3.0).abs() < 1e-9, "e0 {e0}: exit at {th}");
            let th32 = exit_time(1.0f32, 0.0, e0 as f32, c1 as f32, c2 as f32, c3 as f32);
            assert!(
                (th32 - 2.0 / 3.0).abs() < 1e-5,
                "f32, e0 {e0}: exit at {th32}"
            );
        }
        // the same leg through a region's upper bound (mirrored)
        let (c1, c2, c3) = cubic(0.0, -1.0, 0.5, 2.0, 1.0);
        let th = exit_time(-1.0, 0.0, 0.0, c1, c2, c3);
        assert!((th - 2.0 / 3.0).abs() < 1e-9, "upper: exit at {th}");
    }

    /// A small generator for the synthetic cubics (no dependency).
    struct Lcg(u64);

    impl Lcg {
        fn next(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    /// Steps that approach the drive flank's bound (e_b = −4.6e-6 m, the
    /// reference gear's) while decelerating: the cubic's minimum lies a
    /// little past the bound, at θ_m in (0.05, 1.3), by 1e-16 … 1e-8 m,
    /// so G' → 0 at the bracket's end. The exit found must meet the bound
    /// to G's rounding (f32: ~1e-13 m, f64: ~1e-21 m; the state's own
    /// rounding is 4.5e-13 and 8.5e-22 m), and be the first root.
    /// `any`: instead, any step that leaves the bound: random end values
    /// and rates, the start inside by up to a step's travel or on the
    /// bound (a redo's end): transversal crossings, grazes, re-exits.
    fn crossings(prec_f32: bool, any: bool) -> (usize, f64, u32, usize) {
        let mut rng = Lcg(0x5eed_2026_1223);
        let eb = -4.6e-6;
        let (mut cases, mut worst, mut iters, mut over) = (0, 0.0f64, 0, 0);
        while cases < 100_000 {
            let scale = 1e-7 * 10f64.powf(rng.next() - 0.5);
            let (e0, v0, e1, v1) = if any {
                let on = rng.next() < 0.3;
                let e0 = if on {
                    eb
                } else {
                    eb + scale * rng.next().powi(3)
                };
                let r = |rng: &mut Lcg| scale * 4.0 * (rng.next() - 0.5);
                (e0, r(&mut rng), eb + r(&mut rng), r(&mut rng))
            } else {
                let tm = 0.05 + 1.25 * rng.next();
                let depth = 10f64.powf(-16.0 + 8.0 * rng.next());
                let k = scale * (0.3 + rng.next());
                let l = scale * (rng.next() - 0.5) * 0.6;
                // e(θ) = e_b − depth + k (θ − θm)² + l (θ − θm)³
                let e = |t: f64| eb - depth + k * (t - tm).powi(2) + l * (t - tm).powi(3);
                let de = |t: f64| 2.0 * k * (t - tm) + 3.0 * l * (t - tm).powi(2);
                (e(0.0), de(0.0), e(1.0), de(1.0))
            };
            if e0 < eb {
                continue;
            }
            let (c1, c2, c3) = cubic(e0, v0, e1, v1, 1.0);
            // the first root, by bisection in f64 on the same coefficients
            let (th, n, cf, tol) = if prec_f32 {
                let c = [e0 as f32, c1 as f32, c2 as f32, c3 as f32];
                let (g, _) = first_exit(eb as f32, NO_BOUND as f32, c[0], c[1], c[2], c[3]);
                if g.hi > 1.0 {
                    continue;
                }
                let (th, n) = exit_refine_counted(&g);
                (th as f64, n, c.map(|x| x as f64), g.tol as f64)
            } else {
                let (g, _) = first_exit(eb, NO_BOUND, e0, c1, c2, c3);
                if g.hi > 1.0 {
                    continue;
                }
                let (th, n) = exit_refine_counted(&g);
                (th, n, [e0, c1, c2, c3], g.tol)
            };
            let at = |t: f64| cf[0] + t * (cf[1] + t * (cf[2] + t * cf[3]));
            // the bound as the refinement saw it
            let eb = if prec_f32 { eb as f32 as f64 } else { eb };
            let miss = (at(th) - eb).abs();
            // to G's rounding (its tolerance, and as much again for the
            // evaluation here of the rounded coefficients)
            assert!(
                miss <= 2.0 * tol,
                "{:?}: θ* {th}, {n} iterations, misses by {miss:e}",
                (e0, v0, e1, v1)
            );
            if miss > 1e-12 {
                over += 1;
            }
            // no earlier root: the cubic stays inside before θ* (to the
            // miss)
            let before = (0..200)
                .map(|i| at(th * i as f64 / 200.0))
                .fold(f64::INFINITY, f64::min);
            assert!(before >= eb - miss - 1e-22, "an earlier root: {th}");
            worst = worst.max(miss);
            iters = iters.max(n);
            cases += 1;
        }
        (cases, worst, iters, over)
    }

    #[test]
    fn decelerating_crossings_meet_their_bound() {
        for any in [false, true] {
            for f32_prec in [true, false] {
                let (n, worst, iters, over) = crossings(f32_prec, any);
                let what = format!(
                    "{} {}: {n} cases, worst miss {worst:e} m, {over} over 1e-12 m, at most {iters} iterations",
                    if f32_prec { "f32" } else { "f64" },
                    if any { "any crossing" } else { "decelerating" }
                );
                eprintln!("{what}");
                assert!(over == 0, "{what}");
                assert!(
                    iters < CROSSING_ITERATIONS[!f32_prec as usize],
                    "the cap was reached: {what}"
                );
            }
        }
    }

    #[test]
    fn a_start_a_rounding_outside_is_not_a_crossing() {
        // just entered from below, heading in: no way back out
        let (c1, c2, c3) = cubic(-1e-15, 1.0, 1.0, 1.0, 1.0);
        assert_eq!(exit_time(1.0, 0.0, -1e-15, c1, c2, c3), NO_CROSSING);
        // heading out at once: a crossing at the start
        let (c1, c2, c3) = cubic(-1e-15, -1.0, -1.0, -1.0, 1.0);
        assert!(exit_time(1.0, 0.0, -1e-15, c1, c2, c3) < 1e-12);
    }
}
