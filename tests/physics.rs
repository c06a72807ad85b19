//! Physics checks of the model against independent derivations (MODEL.md §3–§6).
//!
//! Every reference value here is computed from scratch in f64 (the paper's
//! pressure, Eq. 11, integrated numerically; std `atan`; the asymptotic limits
//! of MODEL.md §5), never by calling the code under test twice.

mod common;

use common::Rng;
use gearlube_gpu::model::physics::{self, CONTACT_APART, Pair};
use gearlube_gpu::model::*;
use gearlube_gpu::solver::*;
use gearlube_gpu::stepping::ContactEvents;
use gearlube_gpu::stepping::sample_locked::Rk4;

// ---------------------------------------------------------------------------
// helpers
// ---------------------------------------------------------------------------

/// Nodes and weights of n-point Gauss–Legendre on [-1, 1], by Newton on the
/// Legendre recurrence (no tabulated constants to mistype).
fn gauss_legendre(n: usize) -> Vec<(f64, f64)> {
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let mut x = (std::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
        let mut dp = 0.0;
        for _ in 0..100 {
            let (mut p0, mut p1) = (1.0, x);
            for k in 2..=n {
                let p2 = ((2 * k - 1) as f64 * x * p1 - (k - 1) as f64 * p0) / k as f64;
                p0 = p1;
                p1 = p2;
            }
            dp = n as f64 * (x * p1 - p0) / (x * x - 1.0);
            let dx = p1 / dp;
            x -= dx;
            if dx.abs() < 1e-16 {
                break;
            }
        }
        out.push((x, 2.0 / ((1.0 - x * x) * dp * dp)));
    }
    out
}

struct Quad {
    rule: Vec<(f64, f64)>,
}

impl Quad {
    fn new() -> Self {
        Quad {
            rule: gauss_legendre(20),
        }
    }
    fn panel(&self, f: &dyn Fn(f64) -> f64, lo: f64, hi: f64) -> f64 {
        let (m, h) = (0.5 * (lo + hi), 0.5 * (hi - lo));
        self.rule
            .iter()
            .map(|&(x, w)| w * f(m + h * x))
            .sum::<f64>()
            * h
    }
    /// Adaptive bisection: accept a panel when its 20-point value agrees with
    /// the sum over its halves to `abs_tol` scaled by the panel's share of
    /// the interval. Below depth 24 a panel is accepted as it is: there the
    /// integrand's own rounding noise (the pressure formula cancels) is all
    /// that is left, over a width of 2^-24 of the interval. Returns the value
    /// and the sum of |one - two| over accepted panels, an error estimate.
    fn adapt(
        &self,
        f: &dyn Fn(f64) -> f64,
        lo: f64,
        hi: f64,
        whole: f64,
        abs_tol: f64,
        depth: u32,
    ) -> (f64, f64) {
        let one = self.panel(f, lo, hi);
        let mid = 0.5 * (lo + hi);
        let two = self.panel(f, lo, mid) + self.panel(f, mid, hi);
        if (one - two).abs() <= abs_tol * (hi - lo) / whole || depth >= 24 {
            (two, (one - two).abs())
        } else {
            let (v1, e1) = self.adapt(f, lo, mid, whole, abs_tol, depth + 1);
            let (v2, e2) = self.adapt(f, mid, hi, whole, abs_tol, depth + 1);
            (v1 + v2, e1 + e2)
        }
    }
    /// ∫_lo^hi f to about `rel` of ∫|f| (estimated on a coarse pass); panics
    /// unless the error estimate is within 10 `rel` of the result, so a
    /// reference value that is not good enough cannot pass silently.
    fn integrate(&self, f: &dyn Fn(f64) -> f64, lo: f64, hi: f64, rel: f64) -> f64 {
        let n = 64;
        let scale: f64 = (0..n)
            .map(|i| {
                let a = lo + (hi - lo) * i as f64 / n as f64;
                let b = lo + (hi - lo) * (i + 1) as f64 / n as f64;
                self.panel(&|x| f(x).abs(), a, b)
            })
            .sum();
        let (v, err) = self.adapt(f, lo, hi, hi - lo, rel * scale.max(f64::MIN_POSITIVE), 0);
        assert!(
            err <= 10.0 * rel * v.abs(),
            "quadrature error estimate {err:e} for {v:e}"
        );
        v
    }
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

/// The paper's Eq. 11 (pressure at ξ), split into (squeeze, entraining).
/// `xdot` is used as given; the rule ẋ_sq = min(ẋ, 0) is applied by the caller.
fn pressure_eq11(eta: f64, r: f64, x: f64, xdot: f64, u: f64, a: f64, xi: f64) -> (f64, f64) {
    let c = r * x;
    let sq =
        3.0 * eta * r.powi(3) * xdot * (1.0 / (a * a + c).powi(2) - 1.0 / (xi * xi + c).powi(2));
    let sc = c.sqrt();
    let ent = 12.0
        * eta
        * u
        * r
        * r
        * (a * (a * a - c) / (8.0 * c * (c + a * a).powi(2))
            + xi * (xi * xi - c) / (8.0 * c * (c + xi * xi).powi(2))
            + ((a / sc).atan() + (xi / sc).atan()) / (8.0 * c * sc));
    (sq, ent)
}

/// Φ(λ) of MODEL.md §5, closed form in f64 with std atan (independent of
/// `physics::film_phi` and of `math::atan_pos`).
fn phi_closed(l: f64) -> f64 {
    let w = l * l + 1.0;
    (l * (l * l - 1.0) + w * w * l.atan()) / (w * w)
}

fn params_film(eta: f64, w: f64, a: f64, h_min: f64) -> Params<f64> {
    Params::new(
        &Physical {
            viscosity: eta,
            face_width: w,
            film_width: 2.0 * a,
            roughness: h_min,
            ..Default::default()
        },
        &Options {
            model: Model::MNF,
            ..Default::default()
        },
    )
}

/// A pair with the given R and u (its film factors derived from them).
fn pair_with(p: &Params<f64>, r: f64, u: f64) -> Pair<f64> {
    let mut pair = physics::pair_at(p, 0.3 * p.p_b, 100.0);
    pair.r_eq = r;
    pair.u = u;
    physics::pair_film(p, pair, 1.0 / r)
}

/// The film force of one pair at gap x.
fn film_at(p: &Params<f64>, pair: &Pair<f64>, x: f64, xdot: f64) -> (f64, f64) {
    physics::film_force(p, pair, &physics::gap_at(p, x), xdot)
}

const DT: f64 = 1e-5;
const REF_WINDOW: Window = Window {
    discard: 100_000,
    average: 20_000,
};

// ---------------------------------------------------------------------------
// 0. the quadrature itself
// ---------------------------------------------------------------------------

#[test]
fn quadrature_is_accurate() {
    let q = Quad::new();
    // 20-point Gauss–Legendre integrates degree 39 exactly: ∫_{-1}^{1} x^38 = 2/39
    let v = q.panel(&|x: f64| x.powi(38), -1.0, 1.0);
    // tolerance: exact rule, only rounding of ~20 terms of size ≤ 0.1
    assert!(rel(v, 2.0 / 39.0) < 1e-13, "x^38: {v}");
    // a peaked integrand like the squeeze pressure: ∫_{-1}^{1} dx/(x²+c)² with c = 1e-6
    let c: f64 = 1e-6;
    let exact = 1.0 / (c * (1.0 + c)) + (1.0 / c.sqrt()).atan() / c.powf(1.5);
    let v = q.integrate(&|x| 1.0 / (x * x + c).powi(2), -1.0, 1.0, 1e-14);
    // tolerance: requested 1e-14 of ∫|f|; 1e-12 leaves room for rounding of
    // the ~1e3 panel sums and of the closed form itself
    assert!(
        rel(v, exact) < 1e-12,
        "peaked: {v} vs {exact}, rel {}",
        rel(v, exact)
    );
}

// ---------------------------------------------------------------------------
// 1. film force against the integrated pressure of Eq. 11
// ---------------------------------------------------------------------------

#[test]
fn eq11_solves_reynolds() {
    // The pressure used as the reference must itself be right: check Eq. 11
    // against the reduced Reynolds equation (paper Eq. 5) integrated once with
    // p'(0) = 0:  h³ p' = 12 η (u (h - x) + ẋ ξ),  h = x + ξ²/R,
    // and the boundary condition p(-a) = 0.
    let (eta, r, x, xdot, u, a) = (0.25, 0.02, 1e-5, -0.03, 7.0, 1e-4);
    let h = |xi: f64| x + xi * xi / r;
    for &xi in &[-0.9e-4, -0.4e-4, -1e-5, 2e-5, 0.7e-4] {
        let d = 1e-9; // central difference step: truncation ~ (d/√(Rx))² ~ 5e-9 rel.
        let (sp, ep) = pressure_eq11(eta, r, x, xdot, u, a, xi + d);
        let (sm, em) = pressure_eq11(eta, r, x, xdot, u, a, xi - d);
        let dsq = (sp - sm) / (2.0 * d);
        let dent = (ep - em) / (2.0 * d);
        let want_sq = 12.0 * eta * xdot * xi / h(xi).powi(3);
        let want_ent = 12.0 * eta * u * (h(xi) - x) / h(xi).powi(3);
        // tolerance: central differences, step error ~5e-9 and rounding
        // ~eps·p/d ~ 1e-7 relative to p'; 1e-5 is a wide margin that still
        // catches any wrong coefficient or sign
        assert!(
            rel(dsq, want_sq) < 1e-5,
            "squeeze p' at {xi}: {dsq} vs {want_sq}"
        );
        assert!(
            rel(dent, want_ent) < 1e-5,
            "entraining p' at {xi}: {dent} vs {want_ent}"
        );
    }
    let (s, e) = pressure_eq11(eta, r, x, xdot, u, a, -a);
    let (s0, e0) = pressure_eq11(eta, r, x, xdot, u, a, 0.0);
    // tolerance: p(-a) is a difference of equal terms, zero up to rounding of p(0)
    assert!(
        s.abs() <= 1e-14 * s0.abs() && e.abs() <= 1e-14 * e0.abs(),
        "p(-a) = {s}, {e}"
    );
    // sign convention (derived above): a thinning film (ẋ < 0) gives positive pressure
    assert!(s0 > 0.0 && e0 > 0.0);
}

/// Quadrature target, relative to ∫|p|: Eq. 11 cancels (its terms exceed p by
/// up to ~1/(3λ²) ≈ 1e4 at λ = 5.6e-3), so its values carry ~1e-12 relative
/// noise; asking for less would only chase that noise.
const QUAD_REL: f64 = 1e-12;

#[test]
fn film_force_matches_quadrature_of_eq11() {
    let q = Quad::new();
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    let h_min = 2e-6;
    let (mut below, mut above) = (0, 0);
    let mut worst = (0.0f64, 0.0f64);
    for _ in 0..64 {
        let x = rng.log_uniform(h_min, 4e-4);
        let xdot = -rng.uniform(0.0, 0.1);
        let u = rng.uniform(0.0, 20.0);
        let r = rng.log_uniform(0.005, 0.05);
        let a = rng.log_uniform(25e-6, 200e-6);
        let eta = rng.uniform(0.01, 5.2);
        let w = 0.02;
        let lam = a / (r * x).sqrt();
        if lam < 0.3 {
            below += 1
        } else {
            above += 1
        }
        let p = params_film(eta, w, a, h_min);
        let pair = pair_with(&p, r, u);
        let (sq, ent) = film_at(&p, &pair, x, xdot);

        let xdot_sq = xdot.min(0.0);
        let f_sq = w * q.integrate(
            &|xi| pressure_eq11(eta, r, x, xdot_sq, u, a, xi).0,
            -a,
            a,
            QUAD_REL,
        );
        let f_ent = w * q.integrate(
            &|xi| pressure_eq11(eta, r, x, xdot_sq, u, a, xi).1,
            -a,
            a,
            QUAD_REL,
        );
        let (es, ee) = (rel(sq, f_sq), rel(ent, f_ent));
        worst = (worst.0.max(es), worst.1.max(ee));
        // tolerance: the closed form is exact; the quadrature is checked
        // to 10·QUAD_REL = 1e-11, and the pressure formula loses at most
        // ~eps/(3λ²) ≈ 1e-12 to cancellation at the smallest λ here (5.6e-3)
        // [worst 1.1e-12, printed below]. (The brief asked for 1e-9.)
        assert!(
            es < 1e-11 && ee < 1e-11,
            "x={x:e} xdot={xdot:e} u={u} R={r} a={a:e} λ={lam:.3e}: squeeze {sq} vs {f_sq} ({es:e}), entraining {ent} vs {f_ent} ({ee:e})"
        );
    }
    eprintln!(
        "film force vs quadrature: worst relative error squeeze {:.2e}, entraining {:.2e}; λ<0.3: {below}, λ≥0.3: {above}",
        worst.0, worst.1
    );
    // both branches of film_phi must have been exercised
    assert!(below >= 5 && above >= 5, "λ coverage {below} / {above}");
}

#[test]
fn film_force_rules() {
    // MODEL.md §5: squeeze only while the film thins; saturation below h_min.
    let p = params_film(0.25, 0.02, 100e-6, 2e-6);
    let pair = pair_with(&p, 0.02, 5.0);
    let (sq, ent) = film_at(&p, &pair, 1e-5, 0.05);
    let (sq0, ent0) = film_at(&p, &pair, 1e-5, -0.05);
    assert_eq!(sq, 0.0, "a receding film carries no squeeze force");
    assert_eq!(ent, ent0, "the entraining part does not depend on ẋ");
    assert!(
        sq0 > 0.0 && ent0 > 0.0,
        "thinning film pushes the flanks apart"
    );
    let sat = film_at(&p, &pair, 0.5e-6, -0.05);
    let at = film_at(&p, &pair, 2e-6, -0.05);
    assert_eq!(sat, at, "below h_min the force is evaluated at h_min");
}

// ---------------------------------------------------------------------------
// 2. asymptotic limits
// ---------------------------------------------------------------------------

#[test]
fn film_force_limits() {
    // λ → ∞, u = 0: infinite-film squeeze (3π/2) η w R^{3/2} (-ẋ) / x^{3/2}.
    // Expansion: Φ(λ) = π/2 - (8/3) λ^-3 + O(λ^-5) (the 1/λ terms of
    // λ(λ²-1)/(λ²+1)² and of arctan cancel), so the relative correction is
    // -(16/(3π)) λ^-3, not O(1/λ).
    let (eta, w, r, xdot): (f64, f64, f64, f64) = (0.25, 0.02, 0.01, -0.02);
    let big = |lam: f64| {
        let x: f64 = 1e-6;
        let a = lam * (r * x).sqrt();
        let p = params_film(eta, w, a, 1e-9);
        let (sq, ent) = film_at(&p, &pair_with(&p, r, 0.0), x, xdot);
        assert_eq!(ent, 0.0);
        let lim = 1.5 * std::f64::consts::PI * eta * w * r.powf(1.5) * (-xdot) / x.powf(1.5);
        sq / lim - 1.0
    };
    let d4 = big(1e4);
    // tolerance: correction 1.7e-12 at λ = 1e4 plus rounding of a few eps
    assert!(d4.abs() < 1e-11, "λ=1e4: relative {d4:e}");
    // the coefficient of the leading correction, at λ = 100 (1.7e-6, far above
    // rounding); next term is O(λ^-2) relative to it, so 1% is ample
    let d2 = big(100.0) * 1e6;
    let want = -16.0 / (3.0 * std::f64::consts::PI);
    assert!(
        rel(d2, want) < 1e-2,
        "λ=100: (F/F∞-1)·λ³ = {d2}, expected {want}"
    );

    // λ → 0: 8 η w a³ (a u - R ẋ) / (R x³). Φ = (8/3) λ³ (1 - (9/5) λ² + …),
    // so the relative correction is -(9/5) λ².
    let small = |lam: f64| {
        let (a, u) = (10e-6, 3.0);
        let x = (a / lam).powi(2) / r;
        let p = params_film(eta, w, a, 1e-9);
        let (sq, ent) = film_at(&p, &pair_with(&p, r, u), x, xdot);
        let lim_sq = 8.0 * eta * w * a.powi(3) * (-r * xdot) / (r * x.powi(3));
        let lim_ent = 8.0 * eta * w * a.powi(3) * (a * u) / (r * x.powi(3));
        (
            (sq / lim_sq - 1.0),
            (ent / lim_ent - 1.0),
            (sq + ent) / (lim_sq + lim_ent) - 1.0,
        )
    };
    let (s, e, t) = small(1e-3);
    // tolerance: the correction is 1.8e-6 at λ = 1e-3; 2.5e-6 bounds it with rounding room
    for d in [s, e, t] {
        assert!(d.abs() < 2.5e-6, "λ=1e-3: relative {d:e}");
    }
    // coefficient of the leading correction at λ = 1e-2: -9/5, next term O(λ²)
    let (s, _, _) = small(1e-2);
    assert!(
        rel(s * 1e4, -1.8) < 1e-2,
        "λ=1e-2: (F/F0-1)/λ² = {}",
        s * 1e4
    );
    eprintln!(
        "limits: λ=1e4 rel {d4:.2e}; λ=100 coeff {d2:.4} (want {want:.4}); λ=1e-3 rel {t:.2e}"
    );
}

// ---------------------------------------------------------------------------
// 3. the small-λ series of film_phi
// ---------------------------------------------------------------------------

/// MODEL.md's series, summed directly to convergence in f64 (alternating
/// terms decaying by ≥ 1/λ² ≥ 4: 80 terms reach below 1e-40 at λ = 0.5).
fn phi_taylor(l: f64) -> f64 {
    let mut sum = 0.0;
    for n in (1..80).rev() {
        let n = n as f64;
        let s = if (n as u32) % 2 == 1 { 1.0 } else { -1.0 };
        sum += s * 4.0 * n * (n + 1.0) * l.powf(2.0 * n + 1.0) / (2.0 * n + 1.0);
    }
    sum
}

#[test]
fn film_phi_polynomial_matches_series_and_closed_form() {
    let (mut worst64, mut worst32) = (0.0f64, 0.0f64);
    for i in 0..=2000 {
        // λ from 1e-4 to 0.5, log-spaced, and the end point itself
        let l = 1e-4 * (0.5f64 / 1e-4).powf(i as f64 / 2000.0);
        let want = phi_taylor(l);
        let got: f64 = physics::film_phi_series(l);
        // tolerance: the interpolant is within 3e-19 of Φ (scripts/phi_fit.py);
        // evaluating it costs a few eps (its terms sum to 2.5 P at λ = 0.5),
        // the reference sum about as much: 1e-15 is 4.5 eps
        assert!(rel(got, want) < 1e-15, "f64 Φ({l}) = {got} vs {want}");
        worst64 = worst64.max(rel(got, want));
        let got32 = physics::film_phi_series(l as f32) as f64;
        // tolerance: interpolant 1.8e-9, λ rounded to f32 (3 eps_f32 after
        // λ³) and the evaluation (2.5 eps_f32): 1e-6 is ~8 eps_f32
        assert!(rel(got32, want) < 1e-6, "f32 Φ({l}) = {got32} vs {want}");
        worst32 = worst32.max(rel(got32, want));
        if l >= 0.1 {
            // tolerance: the f64 closed form loses ~eps/λ² ≈ 2e-14 at 0.1
            assert!(
                rel(want, phi_closed(l)) < 1e-13,
                "series vs closed form at {l}"
            );
        }
    }
    eprintln!("Φ polynomial vs series: worst relative f64 {worst64:.2e}, f32 {worst32:.2e}");
    // film_phi switches to the closed form at 0.5: both sides agree there
    // within their own accuracy (tolerance: 1e-13 covers the closed form's
    // cancellation, ~eps/λ² ≈ 1e-15 at 0.5, with margin)
    for &l in &[0.5 - 1e-12, 0.5, 0.5 + 1e-12, 1.0, 3.0] {
        let got: f64 = physics::film_phi(l);
        assert!(rel(got, phi_closed(l)) < 1e-13, "Φ({l}) = {got}");
    }
    let lo: f64 = physics::film_phi(0.5 - 1e-12);
    let hi: f64 = physics::film_phi(0.5 + 1e-12);
    let slope = 8.0 * 0.25 / 1.25f64.powi(3);
    let jump = (hi - lo - slope * 2e-12).abs() / phi_closed(0.5);
    // tolerance: both branches are within ~1e-15 of Φ, so 1e-13 relative
    assert!(jump < 1e-13, "jump at 0.5: {jump:e}");
}

// ---------------------------------------------------------------------------
// 4. quasi-static response at low speed
// ---------------------------------------------------------------------------

#[test]
fn quasi_static_mean_at_100rpm() {
    let phys = Physical::default();
    let d = phys.derived();
    let p: Params<f64> = Params::new(
        &phys,
        &Options {
            model: Model::DNF,
            ..Default::default()
        },
    );
    // mean compliance of the rectangular wave: a fraction (ε-1) at 2 k_pair, the rest at k_pair
    let zone = phys.contact_ratio - 1.0;
    let mean_inv_k = zone / (2.0 * d.k_pair) + (1.0 - zone) / d.k_pair;
    let f = phys.torque / phys.base_radius_pinion;
    let expected = d.b + f * mean_inv_k;
    // tolerance: the brief's 205.04 µm is quoted to 0.01 µm
    assert!(
        (expected - 205.04e-6).abs() < 0.01e-6,
        "quasi-static mean {expected:e}"
    );

    let sp = [Speed::new(100.0, phys.teeth_pinion, DT, 1)];
    let mut window_qs = 0.0;
    let (m, _) = run_lane(
        &p,
        &sp,
        REF_WINDOW,
        &mut Rk4::new(DT, 1, ContactEvents::Stepped),
        Start::default(),
        |s| {
            let k = if s.psi < p.zone_u {
                2.0 * p.k_pair
            } else {
                p.k_pair
            };
            window_qs += p.b + p.f_static / k;
        },
    );
    let m = m[0];
    window_qs /= REF_WINDOW.average as f64;
    let r_ideal = rel(m.dte_mean, expected);
    let r_window = rel(m.dte_mean - d.b, window_qs - d.b);
    eprintln!(
        "100 rpm: dte_mean {:.6e}, b + F·mean(1/k) {:.6e} (rel {r_ideal:.2e}); quasi-static over the sampled phases {:.6e} (rel of deflection {r_window:.2e})",
        m.dte_mean, expected, window_qs
    );
    // tolerance (brief): 0.1%. The window holds 16.7 mesh cycles, so its
    // share of double-zone samples differs from ε-1 by up to ~1/16.7 of a cycle.
    assert!(r_ideal < 1e-3);
    // Sharper: against the quasi-static DTE at the very phases sampled, the
    // only difference is dynamics. The ringing after each stiffness switch
    // (a step A = 2.6 µm, decay σ = c/2m_e) integrates to -ΔA·2σ/ω_n² per
    // switch, with ω_n of the zone it rings in: -3.4e-11 m s up into the
    // single zone, +1.7e-11 down into the double zone, so the mean shifts by
    // about -1.4e-9 m (3e-4 of the 5 µm deflection; measured 4.5e-4).
    // 1e-3 is twice the measurement and fails for a wrong stiffness wave.
    assert!(r_window < 1e-3);
}

// ---------------------------------------------------------------------------
// 5. constant stiffness: no excitation, DTE stays static
// ---------------------------------------------------------------------------

#[test]
fn constant_stiffness_stays_static() {
    for &model in &[Model::DNF, Model::MWF] {
        for &rpm in &[1217.0, 3011.0, 5981.0] {
            let run = |eps: f64| {
                let phys = Physical {
                    contact_ratio: eps,
                    ..Default::default()
                };
                let p: Params<f64> = Params::new(
                    &phys,
                    &Options {
                        model,
                        ..Default::default()
                    },
                );
                let sp = [Speed::new(rpm, phys.teeth_pinion, DT, 1)];
                let (m, _) = run_lane(
                    &p,
                    &sp,
                    REF_WINDOW,
                    &mut Rk4::new(DT, 1, ContactEvents::Stepped),
                    Start::default(),
                    |_| {},
                );
                (m[0], phys.derived().dte_static)
            };
            let (m, st) = run(2.0);
            eprintln!(
                "ε=2 {} {rpm}: ODTE {:.2e}, max |DTE-static| {:.2e}",
                model.name(),
                m.odte,
                (m.dte_max - st).abs().max((m.dte_min - st).abs())
            );
            // tolerance (brief): 1e-12 m. With k ≡ k_m (and for MWF the two
            // pairs' Coulomb torques cancelling: both at equal force, opposite
            // sliding, ρ_p+ρ_g constant) the only excitation is rounding, ~1e-21 m.
            assert!(m.odte < 1e-12, "{} {rpm}: ODTE {:e}", model.name(), m.odte);
            assert!((m.dte_max - st).abs() < 1e-12 && (m.dte_min - st).abs() < 1e-12);
            assert_eq!(m.separated_fraction, 0.0);
            // control: the same point with the reference ε = 1.75 vibrates
            let (m, _) = run(1.75);
            assert!(
                m.odte > 1e-8,
                "control at ε=1.75 {} {rpm}: ODTE {:e}",
                model.name(),
                m.odte
            );
        }
    }
}

// ---------------------------------------------------------------------------
// 6. friction only removes energy
// ---------------------------------------------------------------------------

#[test]
fn friction_power_never_positive() {
    let mut cases = vec![];
    for &profile in &[ContactProfile::Exact, ContactProfile::Fourier30] {
        for &model in &[Model::DWF, Model::MWF] {
            for &rpm in &[1217.0, 1613.0, 4217.0] {
                cases.push((profile, model, rpm));
            }
        }
    }
    for (profile, model, rpm) in cases {
        let phys = Physical::default();
        let p: Params<f64> = Params::new(
            &phys,
            &Options {
                model,
                profile,
                ..Default::default()
            },
        );
        let sp = [Speed::new(rpm, phys.teeth_pinion, DT, 1)];
        let w_p = sp[0].omega_p;
        let w_g = w_p * phys.teeth_pinion / phys.teeth_gear;
        let mut worst = f64::NEG_INFINITY; // max of P / (|T_fp| ω_p + |T_fg| ω_g)
        let mut min_p = 0.0f64;
        let mut min_p_apart = 0.0f64;
        let mut n_apart = 0;
        run_lane(
            &p,
            &sp,
            REF_WINDOW,
            &mut Rk4::new(DT, 1, ContactEvents::Stepped),
            Start::default(),
            |s| {
                let f = s.forces;
                let pw = f.t_fp * w_p + f.t_fg * w_g;
                let scale = f.t_fp.abs() * w_p + f.t_fg.abs() * w_g;
                if scale > 0.0 {
                    worst = worst.max(pw / scale);
                }
                min_p = min_p.min(pw);
                if f.contact == CONTACT_APART {
                    n_apart += 1;
                    min_p_apart = min_p_apart.min(pw);
                }
            },
        );
        eprintln!(
            "{profile:?} {} {rpm}: max P/(|T|ω) {worst:.2e}, min P {min_p:.3e} W, samples apart {n_apart}, min P apart {min_p_apart:.3e} W",
            model.name()
        );
        // tolerance (brief): rounding only. P = -Σ F_f u_s ≤ 0 exactly; computed
        // as T_fp ω_p + T_fg ω_g it cancels near the pitch point, to a few eps
        // of the terms.
        assert!(
            worst <= 1e-12,
            "{profile:?} {} {rpm}: positive friction power {worst:e}",
            model.name()
        );
        // not vacuous: μ F u_s is O(10–100 W) at these speeds
        assert!(
            min_p < -1.0,
            "{profile:?} {} {rpm}: friction power never negative",
            model.name()
        );
        if model == Model::MWF && rpm > 1500.0 {
            // the hydrodynamic-friction branch (apart) was exercised too
            assert!(
                n_apart > 0 && min_p_apart < 0.0,
                "{profile:?} MWF {rpm}: no dissipation apart"
            );
        }
    }
}
