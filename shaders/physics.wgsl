// The gear-pair model of MODEL.md: the GPU twin of src/model/math.rs and
// src/model/physics.rs. Same functions, same names, same order; read them
// side by side. `real` (f32 or f64), REAL_MAX and the shared constants come
// from the header the host prepends (src/gpu/shader.rs).

// ---- math.rs ---------------------------------------------------------------
// Polynomials instead of built-ins: f64 built-ins return NaN on lavapipe and
// f32 ones round differently per driver; sqrt and arithmetic are trusted.


fn atan_pos(x: real) -> real {
    let big = x > 1.0;
    var t = select(x, 1.0 / x, big);
    t = t / (1.0 + sqrt(1.0 + t * t));
    t = t / (1.0 + sqrt(1.0 + t * t));
    let z = t * t;
    var p = real(-1.0 / 23.0);
    p = p * z + (1.0 / 21.0);
    p = p * z + (-1.0 / 19.0);
    p = p * z + (1.0 / 17.0);
    p = p * z + (-1.0 / 15.0);
    p = p * z + (1.0 / 13.0);
    p = p * z + (-1.0 / 11.0);
    p = p * z + (1.0 / 9.0);
    p = p * z + (-1.0 / 7.0);
    p = p * z + (1.0 / 5.0);
    p = p * z + (-1.0 / 3.0);
    p = p * z + 1.0;
    let a = 4.0 * t * p;
    return select(a, real(1.57079632679489661923) - a, big);
}

// k[0] z^8 + k[1] z^7 + ... + k[8] by Horner's rule, unrolled (a loop
// would count against lavapipe's loop cap)
fn horner8(z: real, k: array<real, 9>) -> real {
    var s = k[0];
    s = s * z + k[1];
    s = s * z + k[2];
    s = s * z + k[3];
    s = s * z + k[4];
    s = s * z + k[5];
    s = s * z + k[6];
    s = s * z + k[7];
    s = s * z + k[8];
    return s;
}

// (sin, cos) of 2 pi psi, psi in [0, 1]
fn sincos_2pi(psi: real) -> vec2<real> {
    let qi = u32(4.0 * psi + 0.5);
    let q = real(qi);
    let th = real(6.28318530717958647692) * (psi - q * 0.25);
    let z = th * th;
    let s = th * horner8(z, array<real, 9>(1.0 / 355687428096000.0, -1.0 / 1307674368000.0, 1.0 / 6227020800.0, -1.0 / 39916800.0, 1.0 / 362880.0, -1.0 / 5040.0, 1.0 / 120.0, -1.0 / 6.0, 1.0));
    let c = 1.0 - horner8(z, array<real, 9>(1.0 / 6402373705728000.0, -1.0 / 20922789888000.0, 1.0 / 87178291200.0, -1.0 / 479001600.0, 1.0 / 3628800.0, -1.0 / 40320.0, 1.0 / 720.0, -1.0 / 24.0, 0.5)) * z;
    // quadrant q: odd swaps (s, c) -> (c, -s), q >= 2 negates; no switch,
    // which naga may lower to a loop that lavapipe's loop cap would count
    let r = select(vec2<real>(s, c), vec2<real>(c, -s), (qi & 1u) == 1u);
    return select(r, -r, (qi & 2u) == 2u);
}

// ---- physics.rs ------------------------------------------------------------

// FLAG_*, CONTACT_* and the other constants shared with Rust come from the
// generated header (src/gpu/shader.rs).

struct Params {
    inv_me: real,
    rp_over_ip: real,
    rg_over_ig: real,
    f_static: real,
    r_p: real,
    b: real,
    delta_s: real,
    k_pair: real,
    c_damp: real,
    p_b: real,
    s_p: real,
    rho_p0: real,
    rho_g0: real,
    gear_ratio: real,
    eta: real,
    w: real,
    a: real,
    h_min: real,
    mu: real,
    diverge_bound: real,
    flags: u32,
    zone_u: u32,
    speed_first: u32,
    speed_count: u32,
    out_first: u32,
    _pad: u32,
}

// kinematics and phase-only film/friction factors of one pair (physics.rs)
struct Pair {
    rho_p: real,
    rho_g: real,
    r_eq: real,
    u: real,
    u_s: real,
    lam_h: real,
    sq: real,
    ent: real,
    hydro: real,
    lever: real,
}

// both pairs at one phase: a step needs two of these, not four
struct Mesh {
    pair_new: Pair,
    pair_old: Pair,
}

// h^(-1/2), h^(-3/2) of one flank, shared by its two pairs
struct Gap {
    ish: real,
    ih3: real,
}

struct Regime {
    contact: u32,
    double: bool,
    locked: bool,
    sign_new: real,
    sign_old: real,
    // the film's saturation: 0 from the gap, or FILM_FORCED with the
    // saturated flanks' bits
    film: u32,
}

struct Forces {
    f_en: real,
    f_hn_squeeze: real,
    f_hn_entrain: real,
    f_hn: real,
    f_friction: real,
    t_fp: real,
    t_fg: real,
    f_n: real,
    t_mp: real,
    accel: real,
    contact: u32,
    pairs: u32,
}

fn phase_real(psi_u: u32) -> real {
    return real(psi_u) * PHASE_SCALE;
}

// rotation recurrence: error ~ i eps, no 1/sin(theta) amplification.
// Unrolled: lavapipe runs the kernel 3-4x slower with a loop here, even
// when the fourier30 branch is not taken; the CPU twin keeps the loop.
fn rot(z: vec2<real>, r: vec2<real>) -> vec2<real> {
    return vec2<real>(z.x * r.y + z.y * r.x, z.y * r.y - z.x * r.x);
}

fn fourier30(psi: real) -> real {
    let r = sincos_2pi(psi);
    var z = r;
    var sum = r.x;
    z = rot(z, r); sum = sum + z.x / 2.0;
    z = rot(z, r); sum = sum + z.x / 3.0;
    z = rot(z, r); sum = sum + z.x / 4.0;
    z = rot(z, r); sum = sum + z.x / 5.0;
    z = rot(z, r); sum = sum + z.x / 6.0;
    z = rot(z, r); sum = sum + z.x / 7.0;
    z = rot(z, r); sum = sum + z.x / 8.0;
    z = rot(z, r); sum = sum + z.x / 9.0;
    z = rot(z, r); sum = sum + z.x / 10.0;
    z = rot(z, r); sum = sum + z.x / 11.0;
    z = rot(z, r); sum = sum + z.x / 12.0;
    z = rot(z, r); sum = sum + z.x / 13.0;
    z = rot(z, r); sum = sum + z.x / 14.0;
    z = rot(z, r); sum = sum + z.x / 15.0;
    z = rot(z, r); sum = sum + z.x / 16.0;
    z = rot(z, r); sum = sum + z.x / 17.0;
    z = rot(z, r); sum = sum + z.x / 18.0;
    z = rot(z, r); sum = sum + z.x / 19.0;
    z = rot(z, r); sum = sum + z.x / 20.0;
    z = rot(z, r); sum = sum + z.x / 21.0;
    z = rot(z, r); sum = sum + z.x / 22.0;
    z = rot(z, r); sum = sum + z.x / 23.0;
    z = rot(z, r); sum = sum + z.x / 24.0;
    z = rot(z, r); sum = sum + z.x / 25.0;
    z = rot(z, r); sum = sum + z.x / 26.0;
    z = rot(z, r); sum = sum + z.x / 27.0;
    z = rot(z, r); sum = sum + z.x / 28.0;
    z = rot(z, r); sum = sum + z.x / 29.0;
    z = rot(z, r); sum = sum + z.x / 30.0;
    return sum;
}

fn contact_point(p: Params, psi: real) -> real {
    if (p.flags & FLAG_FOURIER) != 0u {
        return p.p_b * 0.5 - p.p_b * real(0.318309886183790671538) * fourier30(psi);
    }
    return p.p_b * psi;
}

// R = n/d and 1/R = d/n from one division, 1/(n d)
fn pair_at(p: Params, s: real, omega_p: real) -> Pair {
    let rho_p = p.rho_p0 + s;
    let rho_g = p.rho_g0 - s;
    let n = 2.0 * rho_p * rho_g;
    let d = rho_p + rho_g;
    let inv_nd = 1.0 / (n * d);
    let u_p = omega_p * rho_p;
    let u_g = omega_p * p.gear_ratio * rho_g;
    let lever = -(p.rp_over_ip * rho_p + p.rg_over_ig * rho_g);
    return pair_film(p, Pair(rho_p, rho_g, n * n * inv_nd, 0.5 * (u_p + u_g), u_p - u_g, 0.0, 0.0, 0.0, 0.0, lever), d * d * inv_nd);
}

fn pair_film(p: Params, pair: Pair, inv_r: real) -> Pair {
    let sr = sqrt(pair.r_eq);
    let k = 3.0 * p.eta * p.w * sr;
    var out = pair;
    out.lam_h = p.a * sr * inv_r;
    out.sq = k * pair.r_eq;
    out.ent = k * p.a * pair.u;
    out.hydro = real(1.57079632679489661923) * p.w * p.eta * pair.u_s * sr;
    return out;
}

fn mesh_at(p: Params, psi: real, omega_p: real) -> Mesh {
    let s_new = contact_point(p, psi);
    return Mesh(pair_at(p, s_new, omega_p), pair_at(p, s_new + p.p_b, omega_p));
}

fn mesh_stiffness(p: Params, double: bool) -> real {
    return select(p.k_pair, 2.0 * p.k_pair, double);
}

fn contact_state(p: Params, e: real) -> u32 {
    let d = e + p.delta_s;
    if d >= 0.0 {
        return CONTACT_DRIVE;
    } else if d + 2.0 * p.b <= 0.0 {
        return CONTACT_BACK;
    }
    return CONTACT_APART;
}

fn regime_at(p: Params, double: bool, e: real) -> Regime {
    return Regime(contact_state(p, e), double, false, 0.0, 0.0, 0u);
}

fn elastic_force(p: Params, contact: u32, k: real, e: real, v: real) -> real {
    if contact == CONTACT_DRIVE {
        return k * (e + p.delta_s) + p.c_damp * v;
    } else if contact == CONTACT_BACK {
        return k * (e + p.delta_s + 2.0 * p.b) + p.c_damp * v;
    }
    return 0.0;
}

// polynomial below PHI_SERIES_BELOW, closed form above: see film_phi in physics.rs
const PHI_SERIES_BELOW = 0.5;

fn film_phi(lam: real) -> real {
    if lam < PHI_SERIES_BELOW {
        return film_phi_series(lam);
    }
    let l2 = lam * lam;
    let w = l2 + 1.0;
    return (lam * (l2 - 1.0) + w * w * atan_pos(lam)) / (w * w);
}

// lam^3 P(lam^2): see film_phi_series in physics.rs
fn film_phi_series(lam: real) -> real {
    let z = lam * lam;
    return film_phi_poly(z) * (z * lam);
}

// P(z), Estrin's scheme; WIDE (f64) comes from the host header
fn film_phi_poly(z: real) -> real {
    let z2 = z * z;
    let z4 = z2 * z2;
    var q: real;
    if WIDE {
        let p0 = real(2.666666666666666666119941) + real(-4.7999999999999988797253) * z;
        let p1 = real(6.857142857142475255861673) + real(-8.888888888837317300093103) * z;
        let p2 = real(10.9090909054252481043998) + real(-12.92307676511740412615039) * z;
        let p3 = real(14.93332885164922315648096) + real(-16.94108827517460983658886) * z;
        let p4 = real(18.94612331617713290495136) + real(-20.93949877552875297698164) * z;
        let p5 = real(22.85766037424250704716938) + real(-24.39480113613356441455585) * z;
        let p6 = real(24.56189172469420582588312) + real(-21.45112796581818968407097) * z;
        let p7 = real(13.84954761726318405696788) + real(-4.723061427375629107443479) * z;
        let q0 = p0 + p1 * z2;
        let q1 = p2 + p3 * z2;
        let q2 = p4 + p5 * z2;
        let q3 = p6 + p7 * z2;
        let o0 = q0 + q1 * z4;
        let o1 = q2 + q3 * z4;
        q = o0 + o1 * (z4 * z4);
    } else {
        let p0 = real(2.666666663456688242592372) + real(-4.799998352907885891590238) * z;
        let p1 = real(6.857002963856228697950295) + real(-8.884315002361225096858985) * z;
        let p2 = real(10.83456537718000368002309) + real(-12.24755155708685770335287) * z;
        let p3 = real(11.37990751963445499863378) + real(-6.091378394435833668714497) * z;
        q = (p0 + p1 * z2) + (p2 + p3 * z2) * z4;
    }
    return q;
}

fn gap_at(p: Params, x: real) -> Gap {
    return gap_of(max(x, p.h_min));
}

fn gap_of(h: real) -> Gap {
    let ih = 1.0 / h;
    let ish = sqrt(h) * ih;
    return Gap(ish, ish * ih);
}

// (branch-free: lanes in both states pay for one square root, not two)
fn gap_in(p: Params, x: real, film: u32, sat: u32) -> Gap {
    return gap_of(select(max(x, p.h_min), p.h_min, (film & sat) != 0u));
}

// (squeeze part, entraining part) of one pair
fn film_force(p: Params, pair: Pair, g: Gap, xdot: real) -> vec2<real> {
    let lam = pair.lam_h * g.ish;
    var q: real;
    if (p.flags & FLAG_PHI_SERIES) != 0u {
        let z = lam * lam;
        q = film_phi_poly(z) * (z * lam * g.ih3);
    } else {
        q = film_phi(lam) * g.ih3;
    }
    let xdot_sq = min(xdot, 0.0);
    return vec2<real>(-(pair.sq * q) * xdot_sq, pair.ent * q);
}

fn hydro_friction(pair: Pair, g: Gap) -> real {
    return pair.hydro * g.ish;
}

fn coulomb_friction(p: Params, f_en_pair: real, sgn: real) -> real {
    return p.mu * abs(f_en_pair) * sgn;
}

fn sign_of(x: real) -> real {
    if x > 0.0 {
        return 1.0;
    } else if x < 0.0 {
        return -1.0;
    }
    return 0.0;
}

fn forces_in(p: Params, reg: Regime, mesh: Mesh, e: real, v: real) -> Forces {
    let pair_new = mesh.pair_new;
    let pair_old = mesh.pair_old;
    let k = mesh_stiffness(p, reg.double);
    let npairs = select(1u, 2u, reg.double);
    let f_en = elastic_force(p, reg.contact, k, e, v);
    let share = select(real(1.0), real(0.5), reg.double);
    let f_en_pair = f_en * share;

    var f_sq = real(0.0);
    var f_ent = real(0.0);
    let has_film = (p.flags & FLAG_FILM) != 0u;
    let in_contact_film = (p.flags & FLAG_FILM_IN_CONTACT) != 0u;
    let apart = reg.contact == CONTACT_APART;
    let x_drive = select(p.h_min, -(e + p.delta_s), apart);
    let g_drive = gap_in(p, x_drive, reg.film, FILM_SAT_DRIVE);
    if has_film && (apart || (in_contact_film && reg.contact == CONTACT_DRIVE)) {
        let f1 = film_force(p, pair_new, g_drive, -v);
        f_sq = f_sq + f1.x;
        f_ent = f_ent + f1.y;
        if reg.double {
            let f2 = film_force(p, pair_old, g_drive, -v);
            f_sq = f_sq + f2.x;
            f_ent = f_ent + f2.y;
        }
    }
    let both = (p.flags & FLAG_FILMS_BOTH) != 0u;
    let x_back = select(p.h_min, e + p.delta_s + 2.0 * p.b, apart);
    let g_back = gap_in(p, x_back, reg.film, FILM_SAT_BACK);
    if has_film && both && (apart || (in_contact_film && reg.contact == CONTACT_BACK)) {
        let f1 = film_force(p, pair_new, g_back, v);
        f_sq = f_sq - f1.x;
        f_ent = f_ent - f1.y;
        if reg.double {
            let f2 = film_force(p, pair_old, g_back, v);
            f_sq = f_sq - f2.x;
            f_ent = f_ent - f2.y;
        }
    }
    let f_hn = f_sq + f_ent;

    // friction's share of DTE'' through the pairs' levers: see physics.rs
    var ff_new = real(0.0);
    var ff_old = real(0.0);
    var accel_f = real(0.0);
    if (p.flags & FLAG_FRICTION) != 0u {
        let old_on = select(real(0.0), real(1.0), reg.double);
        if !apart {
            var sg_new = sign_of(pair_new.u_s);
            var sg_old = sign_of(pair_old.u_s);
            if reg.locked {
                sg_new = reg.sign_new;
                sg_old = reg.sign_old;
            }
            ff_new = coulomb_friction(p, f_en_pair, sg_new);
            ff_old = coulomb_friction(p, f_en_pair, sg_old);
            let per_abs_fen = p.mu * share * (sg_new * pair_new.lever + old_on * sg_old * pair_old.lever);
            accel_f = abs(f_en) * per_abs_fen;
        } else if has_film {
            var ish = g_drive.ish;
            if both {
                ish = g_drive.ish + g_back.ish;
            }
            ff_new = hydro_friction(pair_new, g_drive);
            ff_old = hydro_friction(pair_old, g_drive);
            if both {
                ff_new = ff_new + hydro_friction(pair_new, g_back);
                ff_old = ff_old + hydro_friction(pair_old, g_back);
            }
            let per_ish = pair_new.hydro * pair_new.lever + old_on * pair_old.hydro * pair_old.lever;
            accel_f = ish * per_ish;
        }
        if !reg.double {
            ff_old = 0.0;
        }
    }
    let t_fp = -(ff_new * pair_new.rho_p + ff_old * pair_old.rho_p);
    let t_fg = ff_new * pair_new.rho_g + ff_old * pair_old.rho_g;
    let f_n = f_en + f_hn;
    let accel = (p.f_static - f_en) * p.inv_me + accel_f - f_hn * p.inv_me;
    return Forces(f_en, f_sq, f_ent, f_hn, ff_new + ff_old, t_fp, t_fg, f_n,
                  p.r_p * f_n - t_fp, accel, reg.contact, npairs);
}

fn forces_at(p: Params, psi_u: u32, mesh: Mesh, e: real, v: real) -> Forces {
    let double = psi_u < p.zone_u;
    let reg = regime_at(p, double, e);
    return forces_in(p, reg, mesh, e, v);
}

fn forces(p: Params, psi_u: u32, omega_p: real, e: real, v: real) -> Forces {
    return forces_at(p, psi_u, mesh_at(p, phase_real(psi_u), omega_p), e, v);
}

fn rhs_at(p: Params, psi_u: u32, mesh: Mesh, e: real, v: real) -> vec2<real> {
    return vec2<real>(v, forces_at(p, psi_u, mesh, e, v).accel);
}
