//! The gear-pair model of `MODEL.md`, CPU twin of `shaders/physics.wgsl`.
//!
//! Same functions, same names, same order on both sides. Everything is written
//! in the deviation from static equilibrium, `e = DTE - DTE_static`, which is a
//! few micrometres where DTE is ~205 um: in f32 that keeps the digits that
//! decide contact (MODEL.md §2).

use super::math::{atan_pos, sincos_2pi};
use super::params::Params;
use super::real::Real;

pub const FLAG_FILM: u32 = 1;
pub const FLAG_FRICTION: u32 = 2;
pub const FLAG_FOURIER: u32 = 4;
pub const FLAG_FILMS_BOTH: u32 = 8;
pub const FLAG_FILM_IN_CONTACT: u32 = 16;
/// every λ this instance can reach is below PHI_SERIES_BELOW (set by the
/// host from the geometry): Φ needs only its series
pub const FLAG_PHI_SERIES: u32 = 32;

pub const CONTACT_DRIVE: u32 = 0;
pub const CONTACT_APART: u32 = 1;
pub const CONTACT_BACK: u32 = 2;

/// 2^-32: the mesh phase is a u32 fraction of a cycle, so it wraps by itself
/// and is bit-identical on every backend.
pub const PHASE_SCALE: f64 = 1.0 / 4294967296.0;

/// Kinematics of one tooth pair at distance `s` from A along the LOA.
#[derive(Clone, Copy, Debug)]
pub struct Pair<R> {
    pub rho_p: R,
    pub rho_g: R,
    /// R of paper Eq. 9
    pub r_eq: R,
    /// entraining velocity u
    pub u: R,
    /// sliding velocity u_s
    pub u_s: R,
}

/// What is held fixed across one step of the adaptive solver; the fixed-step
/// path derives it afresh at every stage.
#[derive(Clone, Copy, Debug)]
pub struct Regime<R> {
    pub contact: u32,
    pub double: bool,
    /// use `sign_new`/`sign_old` instead of sign(u_s) for Coulomb friction
    pub locked: bool,
    pub sign_new: R,
    pub sign_old: R,
}

/// Every force of the model at one state, for the stepper and the reductions;
/// also the output element of the kernel's `probe` entry point.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
pub struct Forces<R> {
    pub f_en: R,
    pub f_hn_squeeze: R,
    pub f_hn_entrain: R,
    /// drive-flank film minus back-flank film, both pairs
    pub f_hn: R,
    /// sum of the pairs' friction forces, signed like their sliding
    pub f_friction: R,
    pub t_fp: R,
    pub t_fg: R,
    pub f_n: R,
    /// pinion mesh torque T_mp = r_p F_n - T_fp
    pub t_mp: R,
    /// DTE'' (m/s^2)
    pub accel: R,
    pub contact: u32,
    pub pairs: u32,
}

// SAFETY: repr(C), R is f32 or f64 (sealed), 10 reals then 2 u32: no padding.
unsafe impl<R: Real> bytemuck::Zeroable for Forces<R> {}
unsafe impl<R: Real> bytemuck::Pod for Forces<R> {}

pub fn phase_real<R: Real>(psi_u: u32) -> R {
    R::c(psi_u as f64 * PHASE_SCALE)
}

/// The paper's Eq. 14 with L = 30, sines by the rotation recurrence
/// (sin, cos of (i+1)θ from those of iθ): its error grows like i·eps, where
/// the three-term Chebyshev recurrence amplifies rounding by 1/sin θ near ψ = 0.
pub fn fourier30<R: Real>(psi: R) -> R {
    let (s1, c1) = sincos_2pi(psi);
    let mut s = s1;
    let mut c = c1;
    let mut sum = s1;
    for i in 2..=30 {
        let sn = s * c1 + c * s1;
        c = c * c1 - s * s1;
        s = sn;
        sum = sum + s / R::c(i as f64);
    }
    sum
}

/// s of the newest pair (MODEL.md §3): p_b ψ, or the paper's series.
pub fn contact_point<R: Real>(p: &Params<R>, psi: R) -> R {
    if p.flags & FLAG_FOURIER != 0 {
        p.p_b * R::c(0.5) - p.p_b * R::c(std::f64::consts::FRAC_1_PI) * fourier30(psi)
    } else {
        p.p_b * psi
    }
}

/// Radii of curvature (Eq. 13, 15) and surface velocities (Eq. 16, 19).
pub fn pair_at<R: Real>(p: &Params<R>, s: R, omega_p: R) -> Pair<R> {
    let rho_p = p.rho_p0 + s;
    let rho_g = p.rho_g0 - s;
    let r_eq = R::c(2.0) * rho_p * rho_g / (rho_p + rho_g);
    let u_p = omega_p * rho_p;
    let u_g = omega_p * p.gear_ratio * rho_g;
    Pair {
        rho_p,
        rho_g,
        r_eq,
        u: R::c(0.5) * (u_p + u_g),
        u_s: u_p - u_g,
    }
}

/// Rectangular mesh stiffness from equal pairs.
pub fn mesh_stiffness<R: Real>(p: &Params<R>, double: bool) -> R {
    if double {
        R::c(2.0) * p.k_pair
    } else {
        p.k_pair
    }
}

/// Which flank touches, from the deviation: DTE >= b is e >= -delta_s.
pub fn contact_state<R: Real>(p: &Params<R>, e: R) -> u32 {
    let d = e + p.delta_s;
    if d >= R::zero() {
        CONTACT_DRIVE
    } else if d + R::c(2.0) * p.b <= R::zero() {
        CONTACT_BACK
    } else {
        CONTACT_APART
    }
}

pub fn regime_at<R: Real>(p: &Params<R>, double: bool, e: R) -> Regime<R> {
    Regime {
        contact: contact_state(p, e),
        double,
        locked: false,
        sign_new: R::zero(),
        sign_old: R::zero(),
    }
}

/// Elastic force with backlash (MODEL.md §4): k δ + c·DTE', δ = DTE ∓ b.
pub fn elastic_force<R: Real>(p: &Params<R>, contact: u32, k: R, e: R, v: R) -> R {
    if contact == CONTACT_DRIVE {
        k * (e + p.delta_s) + p.c_damp * v
    } else if contact == CONTACT_BACK {
        k * (e + p.delta_s + R::c(2.0) * p.b) + p.c_damp * v
    } else {
        R::zero()
    }
}

/// Φ(λ) of MODEL.md §5. Below λ = 0.5 the series, above it the closed form,
/// which loses eps/λ² to cancellation for small λ (6e-6 in f32 at the spec's
/// 0.1). 28 terms keep the series' first omitted term below 1e-16 relative at
/// 0.5, and the switch that high means the reference geometry (λ <= 0.46)
/// never leaves the series: on a GPU, lanes on both sides of a branch pay for
/// both, and this function was most of the mixed models' cost on lavapipe.
pub const PHI_SERIES_BELOW: f64 = 0.5;

pub fn film_phi<R: Real>(lam: R) -> R {
    if lam < R::c(PHI_SERIES_BELOW) {
        film_phi_series(lam)
    } else {
        let l2 = lam * lam;
        let w = l2 + R::one();
        (lam * (l2 - R::one()) + w * w * atan_pos(lam)) / (w * w)
    }
}

/// sum_{n=1..28} (-1)^(n+1) 4 n (n+1) / (2n+1) λ^(2n+1), Horner in λ²
pub fn film_phi_series<R: Real>(lam: R) -> R {
    let l2 = lam * lam;
    {
        let mut q = R::c(-4.0 * 28.0 * 29.0 / 57.0);
        q = q * l2 + R::c(4.0 * 27.0 * 28.0 / 55.0);
        q = q * l2 + R::c(-4.0 * 26.0 * 27.0 / 53.0);
        q = q * l2 + R::c(4.0 * 25.0 * 26.0 / 51.0);
        q = q * l2 + R::c(-4.0 * 24.0 * 25.0 / 49.0);
        q = q * l2 + R::c(4.0 * 23.0 * 24.0 / 47.0);
        q = q * l2 + R::c(-4.0 * 22.0 * 23.0 / 45.0);
        q = q * l2 + R::c(4.0 * 21.0 * 22.0 / 43.0);
        q = q * l2 + R::c(-4.0 * 20.0 * 21.0 / 41.0);
        q = q * l2 + R::c(4.0 * 19.0 * 20.0 / 39.0);
        q = q * l2 + R::c(-4.0 * 18.0 * 19.0 / 37.0);
        q = q * l2 + R::c(4.0 * 17.0 * 18.0 / 35.0);
        q = q * l2 + R::c(-4.0 * 16.0 * 17.0 / 33.0);
        q = q * l2 + R::c(4.0 * 15.0 * 16.0 / 31.0);
        q = q * l2 + R::c(-4.0 * 14.0 * 15.0 / 29.0);
        q = q * l2 + R::c(4.0 * 13.0 * 14.0 / 27.0);
        q = q * l2 + R::c(-4.0 * 12.0 * 13.0 / 25.0);
        q = q * l2 + R::c(4.0 * 11.0 * 12.0 / 23.0);
        q = q * l2 + R::c(-4.0 * 10.0 * 11.0 / 21.0);
        q = q * l2 + R::c(4.0 * 9.0 * 10.0 / 19.0);
        q = q * l2 + R::c(-4.0 * 8.0 * 9.0 / 17.0);
        q = q * l2 + R::c(4.0 * 7.0 * 8.0 / 15.0);
        q = q * l2 + R::c(-4.0 * 6.0 * 7.0 / 13.0);
        q = q * l2 + R::c(4.0 * 5.0 * 6.0 / 11.0);
        q = q * l2 + R::c(-4.0 * 4.0 * 5.0 / 9.0);
        q = q * l2 + R::c(4.0 * 3.0 * 4.0 / 7.0);
        q = q * l2 + R::c(-4.0 * 2.0 * 3.0 / 5.0);
        q = q * l2 + R::c(4.0 * 1.0 * 2.0 / 3.0);
        q * l2 * lam
    }
}

/// Film force of one pair (squeeze part, entraining part), MODEL.md §5:
/// 3 η w sqrt(R) (a u - R ẋ_sq) Φ(λ) / x^(3/2), saturated below h_min,
/// squeeze only while the film thins.
pub fn film_force<R: Real>(p: &Params<R>, pair: &Pair<R>, x: R, xdot: R) -> (R, R) {
    let h = x.max(p.h_min);
    let (sr, sh) = (pair.r_eq.sqrt(), h.sqrt());
    let lam = p.a / (sr * sh);
    // where the host has shown λ stays in the series' range, the closed form
    // is not even compiled into the kernel (a GPU pays for both branches)
    let phi = if p.flags & FLAG_PHI_SERIES != 0 {
        film_phi_series(lam)
    } else {
        film_phi(lam)
    };
    let scale = R::c(3.0) * p.eta * p.w * sr * phi / (h * sh);
    let xdot_sq = xdot.min(R::zero());
    (-scale * pair.r_eq * xdot_sq, scale * p.a * pair.u)
}

/// Half-Sommerfeld Couette friction of one pair apart (MODEL.md §6).
pub fn hydro_friction<R: Real>(p: &Params<R>, pair: &Pair<R>, x: R) -> R {
    let h = x.max(p.h_min);
    R::c(0.5 * std::f64::consts::PI) * p.w * p.eta * pair.u_s * (pair.r_eq / h).sqrt()
}

/// Coulomb friction of one pair in contact: μ |F_en,pair|, signed like u_s.
pub fn coulomb_friction<R: Real>(p: &Params<R>, f_en_pair: R, sign: R) -> R {
    p.mu * f_en_pair.abs() * sign
}

/// sign(x) with sign(0) = 0 (`sign_of` because WGSL has a built-in `sign`)
fn sign_of<R: Real>(x: R) -> R {
    if x > R::zero() {
        R::one()
    } else if x < R::zero() {
        -R::one()
    } else {
        R::zero()
    }
}

/// All forces in a given regime. Within a regime this is smooth in (ψ, e, v)
/// apart from the kinks of |F|, min(ẋ, 0) and saturation, which is what the
/// adaptive solver needs.
pub fn forces_in<R: Real>(
    p: &Params<R>,
    reg: &Regime<R>,
    psi: R,
    omega_p: R,
    e: R,
    v: R,
) -> Forces<R> {
    let zero = R::zero();
    let k = mesh_stiffness(p, reg.double);
    let s_new = contact_point(p, psi);
    let pair_new = pair_at(p, s_new, omega_p);
    let pair_old = pair_at(p, s_new + p.p_b, omega_p);
    let npairs = if reg.double { 2u32 } else { 1u32 };
    let f_en = elastic_force(p, reg.contact, k, e, v);
    let f_en_pair = f_en / R::c(npairs as f64);

    let mut f_sq = zero;
    let mut f_ent = zero;
    let has_film = p.flags & FLAG_FILM != 0;
    let in_contact_film = p.flags & FLAG_FILM_IN_CONTACT != 0;
    let apart = reg.contact == CONTACT_APART;
    // drive flank: gap b - DTE; held at h_min while touching (film_in_contact)
    let x_drive = if apart { -(e + p.delta_s) } else { p.h_min };
    if has_film && (apart || (in_contact_film && reg.contact == CONTACT_DRIVE)) {
        let (sq, ent) = film_force(p, &pair_new, x_drive, -v);
        f_sq = f_sq + sq;
        f_ent = f_ent + ent;
        if reg.double {
            let (sq, ent) = film_force(p, &pair_old, x_drive, -v);
            f_sq = f_sq + sq;
            f_ent = f_ent + ent;
        }
    }
    // back flank (option films = "both"): gap b + DTE, pushes DTE up
    let both = p.flags & FLAG_FILMS_BOTH != 0;
    let x_back = if apart {
        e + p.delta_s + R::c(2.0) * p.b
    } else {
        p.h_min
    };
    if has_film && both && (apart || (in_contact_film && reg.contact == CONTACT_BACK)) {
        let (sq, ent) = film_force(p, &pair_new, x_back, v);
        f_sq = f_sq - sq;
        f_ent = f_ent - ent;
        if reg.double {
            let (sq, ent) = film_force(p, &pair_old, x_back, v);
            f_sq = f_sq - sq;
            f_ent = f_ent - ent;
        }
    }
    let f_hn = f_sq + f_ent;

    let mut ff_new = zero;
    let mut ff_old = zero;
    if p.flags & FLAG_FRICTION != 0 {
        if !apart {
            let (sg_new, sg_old) = if reg.locked {
                (reg.sign_new, reg.sign_old)
            } else {
                (sign_of(pair_new.u_s), sign_of(pair_old.u_s))
            };
            ff_new = coulomb_friction(p, f_en_pair, sg_new);
            ff_old = coulomb_friction(p, f_en_pair, sg_old);
        } else if has_film {
            ff_new = hydro_friction(p, &pair_new, x_drive);
            ff_old = hydro_friction(p, &pair_old, x_drive);
            if both {
                ff_new = ff_new + hydro_friction(p, &pair_new, x_back);
                ff_old = ff_old + hydro_friction(p, &pair_old, x_back);
            }
        }
        if !reg.double {
            ff_old = zero;
        }
    }
    let t_fp = -(ff_new * pair_new.rho_p + ff_old * pair_old.rho_p);
    let t_fg = ff_new * pair_new.rho_g + ff_old * pair_old.rho_g;
    let f_n = f_en + f_hn;
    let accel = (p.f_static - f_n) * p.inv_me + p.rp_over_ip * t_fp - p.rg_over_ig * t_fg;
    Forces {
        f_en,
        f_hn_squeeze: f_sq,
        f_hn_entrain: f_ent,
        f_hn,
        f_friction: ff_new + ff_old,
        t_fp,
        t_fg,
        f_n,
        t_mp: p.r_p * f_n - t_fp,
        accel,
        contact: reg.contact,
        pairs: npairs,
    }
}

/// All forces at a state of the fixed-step path: zone from the exact phase.
pub fn forces<R: Real>(p: &Params<R>, psi_u: u32, omega_p: R, e: R, v: R) -> Forces<R> {
    let double = psi_u < p.zone_u;
    let reg = regime_at(p, double, e);
    forces_in(p, &reg, phase_real(psi_u), omega_p, e, v)
}

/// Right-hand side (e', v') of the fixed-step path.
pub fn rhs<R: Real>(p: &Params<R>, psi_u: u32, omega_p: R, e: R, v: R) -> (R, R) {
    (v, forces(p, psi_u, omega_p, e, v).accel)
}
