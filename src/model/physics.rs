//! The gear-pair model of `MODEL.md`, CPU twin of `shaders/physics.wgsl`.
//!
//! Same functions, same names, same order on both sides. Everything is written
//! in the deviation from static equilibrium, `e = DTE - DTE_static`, which is a
//! few micrometres where DTE is ~205 um: in f32 that keeps the digits that
//! decide contact (MODEL.md §2).

use super::math::{atan_pos, sincos_2pi};
use super::params::Params;
use super::real::Real;

// the model switches and Φ's switch point live with the Params that carry
// them (the host sets them from the description); the physics reads them
pub use super::params::{
    FLAG_FILM, FLAG_FILM_IN_CONTACT, FLAG_FILMS_BOTH, FLAG_FOURIER, FLAG_FRICTION, FLAG_PHI_SERIES,
    PHI_SERIES_BELOW,
};

pub const CONTACT_DRIVE: u32 = 0;
pub const CONTACT_APART: u32 = 1;
pub const CONTACT_BACK: u32 = 2;

/// `Regime::film`: the film's saturation at h_min from the gap (0), or
/// forced (`FILM_FORCED`, with the saturated flanks' bits): a stepper that
/// locates the saturation edge (`stepping::events`) holds the saturated
/// force in every stage of a leg that started saturated, where a stage
/// strays above h_min. (The other way the film stays as the gap has it: the
/// unsaturated force continued below h_min grows like h^-3/2, and a stage
/// that strays there takes a step stiffer than the substeps were chosen
/// for; the trial leg that holds the kink is redone to the edge anyway.)
pub const FILM_FORCED: u32 = 1;
pub const FILM_SAT_DRIVE: u32 = 2;
pub const FILM_SAT_BACK: u32 = 4;

/// 2^-32: the mesh phase is a u32 fraction of a cycle, so it wraps by itself
/// and is bit-identical on every backend.
pub const PHASE_SCALE: f64 = 1.0 / 4294967296.0;

/// Kinematics of one tooth pair at distance `s` from A along the LOA, and
/// the factors of its film and friction forces that depend only on where the
/// pair is (phase-only: one RK4 step needs them at two phases, not four).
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
    /// a / sqrt(R): λ = lam_h / sqrt(h)
    pub lam_h: R,
    /// 3 η w R^{3/2}: squeeze force = sq Φ(λ) (-ẋ_sq) / h^{3/2}
    pub sq: R,
    /// 3 η w sqrt(R) a u: entraining force = ent Φ(λ) / h^{3/2}
    pub ent: R,
    /// (π/2) w η u_s sqrt(R): hydrodynamic friction = hydro / sqrt(h)
    pub hydro: R,
    /// DTE'' per unit friction force of this pair, -(ρ_p r_p/I_p + ρ_g r_g/I_g)
    pub lever: R,
}

/// Both pairs at one mesh phase (the old one one base pitch behind).
#[derive(Clone, Copy, Debug)]
pub struct Mesh<R> {
    pub pair_new: Pair<R>,
    pub pair_old: Pair<R>,
}

/// Powers of one flank's film thickness h = max(x, h_min), shared by both
/// pairs on that flank.
#[derive(Clone, Copy, Debug)]
pub struct Gap<R> {
    /// h^{-1/2}
    pub ish: R,
    /// h^{-3/2}
    pub ih3: R,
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
    /// the film's saturation: from the gap, or forced (`FILM_FORCED`)
    pub film: u32,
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
/// R = n/d and 1/R = d/n from one division, 1/(n d).
pub fn pair_at<R: Real>(p: &Params<R>, s: R, omega_p: R) -> Pair<R> {
    let rho_p = p.rho_p0 + s;
    let rho_g = p.rho_g0 - s;
    let n = R::c(2.0) * rho_p * rho_g;
    let d = rho_p + rho_g;
    let inv_nd = R::one() / (n * d);
    let u_p = omega_p * rho_p;
    let u_g = omega_p * p.gear_ratio * rho_g;
    pair_film(
        p,
        Pair {
            rho_p,
            rho_g,
            r_eq: n * n * inv_nd,
            u: R::c(0.5) * (u_p + u_g),
            u_s: u_p - u_g,
            lam_h: R::zero(),
            sq: R::zero(),
            ent: R::zero(),
            hydro: R::zero(),
            lever: -(p.rp_over_ip * rho_p + p.rg_over_ig * rho_g),
        },
        d * d * inv_nd,
    )
}

/// The phase-only factors of MODEL.md §5 and §6 from R (and 1/R), u, u_s.
pub fn pair_film<R: Real>(p: &Params<R>, pair: Pair<R>, inv_r: R) -> Pair<R> {
    let sr = pair.r_eq.sqrt();
    let k = R::c(3.0) * p.eta * p.w * sr;
    Pair {
        lam_h: p.a * sr * inv_r,
        sq: k * pair.r_eq,
        ent: k * p.a * pair.u,
        hydro: R::c(0.5 * std::f64::consts::PI) * p.w * p.eta * pair.u_s * sr,
        ..pair
    }
}

/// Both pairs at phase ψ.
pub fn mesh_at<R: Real>(p: &Params<R>, psi: R, omega_p: R) -> Mesh<R> {
    let s_new = contact_point(p, psi);
    Mesh {
        pair_new: pair_at(p, s_new, omega_p),
        pair_old: pair_at(p, s_new + p.p_b, omega_p),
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
        film: 0,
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

pub fn film_phi<R: Real>(lam: R) -> R {
    if lam < R::c(PHI_SERIES_BELOW) {
        film_phi_series(lam)
    } else {
        let l2 = lam * lam;
        let w = l2 + R::one();
        (lam * (l2 - R::one()) + w * w * atan_pos(lam)) / (w * w)
    }
}

/// Φ(λ) = λ³ P(λ²) for λ <= 0.5, P the Chebyshev interpolant of Φ/λ³ on
/// λ² in [0, 1/4] (scripts/phi_fit.py, 50-digit arithmetic): degree 7 for
/// f32 (relative error 1.8e-9), 15 for f64 (3e-19). The Taylor series of
/// MODEL.md needs 16 and 32 terms for the same accuracy at λ = 0.5 (its
/// radius of convergence is 1, the interpolant's error falls like 17.9^-n),
/// and evaluating this was most of the mixed models' cost on lavapipe.
/// Estrin's scheme: fewer dependent steps than Horner, same rounding class
/// (the coefficients alternate; Σ|c_k| (1/4)^k / P(1/4) = 2.5).
pub fn film_phi_series<R: Real>(lam: R) -> R {
    let z = lam * lam;
    film_phi_poly(z) * (z * lam)
}

/// P(z) of `film_phi_series`.
pub fn film_phi_poly<R: Real>(z: R) -> R {
    let z2 = z * z;
    let z4 = z2 * z2;
    let c = |x: f64| R::c(x);
    if R::WIDE {
        let p0 = c(PHI_F64[0]) + c(PHI_F64[1]) * z;
        let p1 = c(PHI_F64[2]) + c(PHI_F64[3]) * z;
        let p2 = c(PHI_F64[4]) + c(PHI_F64[5]) * z;
        let p3 = c(PHI_F64[6]) + c(PHI_F64[7]) * z;
        let p4 = c(PHI_F64[8]) + c(PHI_F64[9]) * z;
        let p5 = c(PHI_F64[10]) + c(PHI_F64[11]) * z;
        let p6 = c(PHI_F64[12]) + c(PHI_F64[13]) * z;
        let p7 = c(PHI_F64[14]) + c(PHI_F64[15]) * z;
        let q0 = p0 + p1 * z2;
        let q1 = p2 + p3 * z2;
        let q2 = p4 + p5 * z2;
        let q3 = p6 + p7 * z2;
        let o0 = q0 + q1 * z4;
        let o1 = q2 + q3 * z4;
        o0 + o1 * (z4 * z4)
    } else {
        let p0 = c(PHI_F32[0]) + c(PHI_F32[1]) * z;
        let p1 = c(PHI_F32[2]) + c(PHI_F32[3]) * z;
        let p2 = c(PHI_F32[4]) + c(PHI_F32[5]) * z;
        let p3 = c(PHI_F32[6]) + c(PHI_F32[7]) * z;
        let q0 = p0 + p1 * z2;
        let q1 = p2 + p3 * z2;
        q0 + q1 * z4
    }
}

/// Coefficients of P, lowest degree first (printed by scripts/phi_fit.py;
/// shaders/physics.wgsl holds the same digits).
// the digits as printed, so the WGSL copy can be compared with them
#[allow(clippy::excessive_precision)]
pub const PHI_F32: [f64; 8] = [
    2.666666663456688242592372,
    -4.799998352907885891590238,
    6.857002963856228697950295,
    -8.884315002361225096858985,
    10.83456537718000368002309,
    -12.24755155708685770335287,
    11.37990751963445499863378,
    -6.091378394435833668714497,
];
#[allow(clippy::excessive_precision)]
pub const PHI_F64: [f64; 16] = [
    2.666666666666666666119941,
    -4.7999999999999988797253,
    6.857142857142475255861673,
    -8.888888888837317300093103,
    10.9090909054252481043998,
    -12.92307676511740412615039,
    14.93332885164922315648096,
    -16.94108827517460983658886,
    18.94612331617713290495136,
    -20.93949877552875297698164,
    22.85766037424250704716938,
    -24.39480113613356441455585,
    24.56189172469420582588312,
    -21.45112796581818968407097,
    13.84954761726318405696788,
    -4.723061427375629107443479,
];

/// Film thickness powers of one flank at gap x, saturated below h_min.
/// sqrt(h) and 1/h are independent (on the critical path of every stage,
/// their latencies overlap where 1/sqrt(h) would add them).
pub fn gap_at<R: Real>(p: &Params<R>, x: R) -> Gap<R> {
    gap_of(x.max(p.h_min))
}

/// The powers of a film thickness h.
pub fn gap_of<R: Real>(h: R) -> Gap<R> {
    let ih = R::one() / h;
    let ish = h.sqrt() * ih;
    Gap { ish, ih3: ish * ih }
}

/// One flank's film powers in the regime's saturation (`Regime::film`,
/// `sat` that flank's bit): held at h_min where forced so, else from the
/// gap (one thickness, then its powers: on a GPU, lanes on both sides of a
/// branch would pay for two square roots).
pub fn gap_in<R: Real>(p: &Params<R>, x: R, film: u32, sat: u32) -> Gap<R> {
    gap_of(if film & sat != 0 {
        p.h_min
    } else {
        x.max(p.h_min)
    })
}

/// Film force of one pair (squeeze part, entraining part), MODEL.md §5:
/// 3 η w sqrt(R) (a u - R ẋ_sq) Φ(λ) / h^(3/2), h = max(x, h_min),
/// squeeze only while the film thins.
pub fn film_force<R: Real>(p: &Params<R>, pair: &Pair<R>, g: &Gap<R>, xdot: R) -> (R, R) {
    let lam = pair.lam_h * g.ish;
    // where the host has shown λ stays in the polynomial's range, the closed
    // form is not even compiled into the kernel (a GPU pays for both branches);
    // λ³ h^{-3/2} is formed while the polynomial is evaluated
    let q = if p.flags & FLAG_PHI_SERIES != 0 {
        let z = lam * lam;
        film_phi_poly(z) * (z * lam * g.ih3)
    } else {
        film_phi(lam) * g.ih3
    };
    let xdot_sq = xdot.min(R::zero());
    (-(pair.sq * q) * xdot_sq, pair.ent * q)
}

/// Half-Sommerfeld Couette friction of one pair apart (MODEL.md §6):
/// (π/2) w η u_s sqrt(R / h).
pub fn hydro_friction<R: Real>(pair: &Pair<R>, g: &Gap<R>) -> R {
    pair.hydro * g.ish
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
pub fn forces_in<R: Real>(p: &Params<R>, reg: &Regime<R>, mesh: &Mesh<R>, e: R, v: R) -> Forces<R> {
    let zero = R::zero();
    let (pair_new, pair_old) = (&mesh.pair_new, &mesh.pair_old);
    let k = mesh_stiffness(p, reg.double);
    let npairs = if reg.double { 2u32 } else { 1u32 };
    let f_en = elastic_force(p, reg.contact, k, e, v);
    let share = if reg.double { R::c(0.5) } else { R::one() };
    let f_en_pair = f_en * share;

    let mut f_sq = zero;
    let mut f_ent = zero;
    let has_film = p.flags & FLAG_FILM != 0;
    let in_contact_film = p.flags & FLAG_FILM_IN_CONTACT != 0;
    let apart = reg.contact == CONTACT_APART;
    // drive flank: gap b - DTE; held at h_min while touching (film_in_contact)
    let x_drive = if apart { -(e + p.delta_s) } else { p.h_min };
    let g_drive = gap_in(p, x_drive, reg.film, FILM_SAT_DRIVE);
    if has_film && (apart || (in_contact_film && reg.contact == CONTACT_DRIVE)) {
        let (sq, ent) = film_force(p, pair_new, &g_drive, -v);
        f_sq = f_sq + sq;
        f_ent = f_ent + ent;
        if reg.double {
            let (sq, ent) = film_force(p, pair_old, &g_drive, -v);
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
    let g_back = gap_in(p, x_back, reg.film, FILM_SAT_BACK);
    if has_film && both && (apart || (in_contact_film && reg.contact == CONTACT_BACK)) {
        let (sq, ent) = film_force(p, pair_new, &g_back, v);
        f_sq = f_sq - sq;
        f_ent = f_ent - ent;
        if reg.double {
            let (sq, ent) = film_force(p, pair_old, &g_back, v);
            f_sq = f_sq - sq;
            f_ent = f_ent - ent;
        }
    }
    let f_hn = f_sq + f_ent;

    // friction forces of the pairs, and their share of DTE'' (through the
    // pairs' levers): in contact |F_en| times a phase-only factor, apart
    // h^{-1/2} times one, so the friction adds two operations, not eight, to
    // the chain from the state to DTE''
    let mut ff_new = zero;
    let mut ff_old = zero;
    let mut accel_f = zero;
    if p.flags & FLAG_FRICTION != 0 {
        let old_on = if reg.double { R::one() } else { zero };
        if !apart {
            let (sg_new, sg_old) = if reg.locked {
                (reg.sign_new, reg.sign_old)
            } else {
                (sign_of(pair_new.u_s), sign_of(pair_old.u_s))
            };
            ff_new = coulomb_friction(p, f_en_pair, sg_new);
            ff_old = coulomb_friction(p, f_en_pair, sg_old);
            let per_abs_fen =
                p.mu * share * (sg_new * pair_new.lever + old_on * sg_old * pair_old.lever);
            accel_f = f_en.abs() * per_abs_fen;
        } else if has_film {
            let ish = if both {
                g_drive.ish + g_back.ish
            } else {
                g_drive.ish
            };
            ff_new = hydro_friction(pair_new, &g_drive);
            ff_old = hydro_friction(pair_old, &g_drive);
            if both {
                ff_new = ff_new + hydro_friction(pair_new, &g_back);
                ff_old = ff_old + hydro_friction(pair_old, &g_back);
            }
            let per_ish =
                pair_new.hydro * pair_new.lever + old_on * pair_old.hydro * pair_old.lever;
            accel_f = ish * per_ish;
        }
        if !reg.double {
            ff_old = zero;
        }
    }
    let t_fp = -(ff_new * pair_new.rho_p + ff_old * pair_old.rho_p);
    let t_fg = ff_new * pair_new.rho_g + ff_old * pair_old.rho_g;
    let f_n = f_en + f_hn;
    // = (F_static - F_n)/m_e + r_p T_fp/I_p - r_g T_fg/I_g, the film (the
    // longest chain) entering last
    let accel = (p.f_static - f_en) * p.inv_me + accel_f - f_hn * p.inv_me;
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

/// All forces at a state of the fixed-step path, the pairs already known at
/// its phase: zone from the exact phase.
pub fn forces_at<R: Real>(p: &Params<R>, psi_u: u32, mesh: &Mesh<R>, e: R, v: R) -> Forces<R> {
    let double = psi_u < p.zone_u;
    let reg = regime_at(p, double, e);
    forces_in(p, &reg, mesh, e, v)
}

/// All forces at a state of the fixed-step path.
pub fn forces<R: Real>(p: &Params<R>, psi_u: u32, omega_p: R, e: R, v: R) -> Forces<R> {
    forces_at(p, psi_u, &mesh_at(p, phase_real(psi_u), omega_p), e, v)
}

/// Right-hand side (e', v') of the fixed-step path.
pub fn rhs_at<R: Real>(p: &Params<R>, psi_u: u32, mesh: &Mesh<R>, e: R, v: R) -> (R, R) {
    (v, forces_at(p, psi_u, mesh, e, v).accel)
}
