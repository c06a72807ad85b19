// Contact events located inside every RK4 step: twin of
// src/stepping/events.rs (MODEL.md §11). A step is taken in legs, one RK4
// evaluation each: a trial to the step's end in the trajectory's region,
// and where its Hermite leaves the region, a redo to the crossing and a new
// trial from there in the region entered. integrate.wgsl runs one leg per
// loop iteration, so a lane that crosses does its extra legs while the
// others go on stepping.

// the pipeline's scheme: 0 stepped, 1 located (stepping::ContactEvents)
override EVENTS: u32 = 0u;

// the guard of a bound on a step's Hermite (events.rs): G monotone in
// [lo, hi], its root the exit; tol its rounding
struct Guard {
    g0: real,
    d1: real,
    d2: real,
    d3: real,
    lo: real,
    hi: real,
    tol: real,
}

fn guard_at(g: Guard, th: real) -> vec2<real> {
    return vec2<real>(g.g0 + th * (g.d1 + th * (g.d2 + th * g.d3)), g.d1 + th * (2.0 * g.d2 + 3.0 * g.d3 * th));
}

// a refinement's iterate, its bracket, converged
struct Refine {
    th: real,
    lo: real,
    hi: real,
    done: bool,
}

// one safeguarded Newton iteration (events.rs), none once converged (no
// early return: a block skipped where every lane has converged)
fn newton_step(x: Refine, g: Guard) -> Refine {
    var y = x;
    if !x.done {
        let gd = guard_at(g, x.th);
        if abs(gd.x) <= g.tol {
            y.done = true;
        } else {
            let lo = select(x.lo, x.th, gd.x > 0.0);
            let hi = select(x.th, x.hi, gd.x > 0.0);
            let n = x.th - gd.x / gd.y;
            y = Refine(select(0.5 * (lo + hi), n, n > lo && n < hi), lo, hi, hi - lo <= 2.0 * REAL_EPSILON * hi);
        }
    }
    return y;
}

// the root nearest t of G's quadratic Taylor polynomial at t (events.rs)
fn taylor_root(g: Guard, t: real) -> real {
    let gd = guard_at(g, t);
    let q = 2.0 * g.d2 + 6.0 * g.d3 * t;
    let disc = gd.y * gd.y - 2.0 * q * gd.x;
    return t + 2.0 * gd.x / (sqrt(max(disc, 0.0)) - gd.y);
}

fn refine_start(g: Guard) -> real {
    let g_lo = guard_at(g, g.lo).x;
    let g_hi = guard_at(g, g.hi).x;
    let ta = taylor_root(g, g.hi);
    let tb = taylor_root(g, g.lo);
    let oka = ta > g.lo && ta < g.hi;
    let okb = tb > g.lo && tb < g.hi;
    let va = abs(guard_at(g, ta).x);
    let vb = abs(guard_at(g, tb).x);
    let rf = g.lo + (g.hi - g.lo) * (g_lo / (g_lo - g_hi));
    return select(select(rf, tb, okb), ta, oka && (!okb || va <= vb));
}

// the cubic's critical points (events.rs `critical_points`)
struct Critical {
    t1: real,
    t2: real,
    is_real: bool,
}

fn critical_points(c1: real, c2: real, c3: real) -> Critical {
    let none = real(NO_CROSSING);
    let qa = 3.0 * c3;
    let qb = 2.0 * c2;
    let disc = qb * qb - 4.0 * qa * c1;
    let sq = sqrt(max(disc, 0.0));
    let qq = -0.5 * (qb + select(-sq, sq, qb >= 0.0));
    // qq / qa and c1 / qq from one division (events.rs)
    let qa1 = select(1.0, qa, qa != 0.0);
    let qq1 = select(1.0, qq, qq != 0.0);
    let rr = 1.0 / (qa1 * qq1);
    return Critical(select(none, qq * qq1 * rr, qa != 0.0), select(none, c1 * qa1 * rr, qq != 0.0), disc >= 0.0);
}

// the cubic e0 + c1 θ + c2 θ² + c3 θ³ leaving [lo, up]: the guard of the
// bound it leaves by, whether that is the lower one (events.rs)
struct Exit {
    g: Guard,
    below: bool,
}

fn first_exit(lo_b: real, up_b: real, e0: real, c1: real, c2: real, c3: real) -> Exit {
    let none = real(NO_CROSSING);
    let cr = critical_points(c1, c2, c3);
    let lo = min(lo_b, e0);
    let up = max(up_b, e0);
    let e1 = e0 + 1.0 * (c1 + 1.0 * (c2 + 1.0 * c3));
    let out1 = e1 < lo || e1 > up;
    var hi = select(none, 1.0, out1);
    var below = out1 && e1 < lo;
    let c1_in = cr.is_real && cr.t1 > 0.0 && cr.t1 < 1.0;
    let c2_in = cr.is_real && cr.t2 > 0.0 && cr.t2 < 1.0;
    let ea = e0 + cr.t1 * (c1 + cr.t1 * (c2 + cr.t1 * c3));
    let in_a = c1_in && (ea < lo || ea > up) && cr.t1 < hi;
    hi = select(hi, cr.t1, in_a);
    below = select(below, ea < lo, in_a);
    let eb = e0 + cr.t2 * (c1 + cr.t2 * (c2 + cr.t2 * c3));
    let in_b = c2_in && (eb < lo || eb > up) && cr.t2 < hi;
    hi = select(hi, cr.t2, in_b);
    below = select(below, eb < lo, in_b);
    // the last critical point before it: the monotone bracket's start
    var a = real(0.0);
    a = select(a, cr.t1, c1_in && cr.t1 < hi && cr.t1 > a);
    a = select(a, cr.t2, c2_in && cr.t2 < hi && cr.t2 > a);
    let s = select(real(-1.0), real(1.0), below);
    let bound = select(up, lo, below);
    let g0 = s * (e0 - bound);
    let d1 = s * c1;
    let d2 = s * c2;
    let d3 = s * c3;
    let tol = REAL_EPSILON * (abs(g0) + abs(d1) + abs(d2) + abs(d3));
    return Exit(Guard(g0, d1, d2, d3, a, hi, tol), below);
}

fn newton_steps4(x: Refine, g: Guard) -> Refine {
    return newton_step(newton_step(newton_step(newton_step(x, g), g), g), g);
}

// the loop iterations of the refinements (`exit_refine`) of the legs
// this lane-loop iteration (integrate.wgsl `lane_run`, which clears and
// counts it; counted budget only)
var<private> refine_passes: u32;

// The Newton iterations of a refinement, at most CROSSING_ITERATIONS (12
// f32, 16 f64: four times `newton_steps4` unrolled), each a no-op once
// converged, as the glue picks them
// (`newton_iterations`, src/gpu/shader.rs `group_glue`): a software driver
// runs every instruction whatever the lanes' masks, and leaves a loop only
// when no lane is left in it. Unrolled, every leg of every lane pays for
// all of them (on lavapipe 0.35x a stepped leg); as a loop they go round as
// often as the group's slowest lane needs, once where none crosses, but a
// loop counts against lavapipe's loop cap, so only where the lane loop
// counts its group's iterations (the counted budget). The same iterations
// either way.
fn newton_unrolled(x0: Refine, g: Guard) -> Refine {
    var x = newton_steps4(x0, g);
    x = newton_steps4(x, g);
    x = newton_steps4(x, g);
    if WIDE {
        x = newton_steps4(x, g);
    }
    return x;
}

fn newton_loop(x0: Refine, g: Guard) -> Refine {
    var x = x0;
    var n = 0u;
    loop {
        n = n + 1u;
        if x.done || n > CROSSING_ITERATIONS {
            break;
        }
        x = newton_step(x, g);
    }
    refine_passes = refine_passes + n;
    return x;
}

// the root in [lo, hi], to G's rounding, none where the cubic stays inside
// (hi > 1: the result is not used)
fn exit_refine(g: Guard) -> real {
    let at_lo = guard_at(g, g.lo).x <= g.tol;
    let x = Refine(select(refine_start(g), g.lo, at_lo), g.lo, g.hi, at_lo || g.hi > 1.0);
    return newton_iterations(x, g).th;
}

// the region of a state: its contact and the flanks whose film is saturated
fn region_of(p: Params, e: real) -> u32 {
    let c = contact_state(p, e);
    if c != CONTACT_APART || (p.flags & FLAG_FILM) == 0u {
        return c;
    }
    var r = c;
    r = r | select(0u, REGION_SAT_DRIVE, -(e + p.delta_s) < p.h_min);
    r = r | select(0u, REGION_SAT_BACK, (p.flags & FLAG_FILMS_BOTH) != 0u && e + p.delta_s + 2.0 * p.b < p.h_min);
    return r;
}

// region r as an interval of e: (lower bound, region below, upper bound,
// region above)
fn bounds(p: Params, r: u32) -> vec4<real> {
    let far = real(NO_BOUND);
    let film = (p.flags & FLAG_FILM) != 0u;
    let both = film && (p.flags & FLAG_FILMS_BOTH) != 0u;
    let drive = -p.delta_s;
    let back = -p.delta_s - 2.0 * p.b;
    let sat_d = drive - p.h_min;
    let sat_b = back + p.h_min;
    let apart = real(CONTACT_APART);
    let sd = real(select(0u, REGION_SAT_DRIVE, film));
    let sb = real(select(0u, REGION_SAT_BACK, both));
    var x = vec4<real>(
        select(back, sat_b, both), select(real(CONTACT_BACK), apart + real(REGION_SAT_BACK), both),
        select(drive, sat_d, film), select(real(CONTACT_DRIVE), apart + real(REGION_SAT_DRIVE), film));
    x = select(x, vec4<real>(back, real(CONTACT_BACK), sat_b, apart), (r & REGION_SAT_BACK) != 0u);
    x = select(x, vec4<real>(sat_d, apart, drive, real(CONTACT_DRIVE)), (r & REGION_SAT_DRIVE) != 0u);
    x = select(x, vec4<real>(-far, real(r), back, apart + sb), r == CONTACT_BACK);
    x = select(x, vec4<real>(drive, apart + sd, far, real(r)), r == CONTACT_DRIVE);
    return x;
}

// (θ*, the region entered) of the first crossing out of region r
fn crossing(p: Params, r: u32, e0: real, v0: real, e1: real, v1: real, h: real) -> vec2<real> {
    let de = e1 - e0;
    let c1 = h * v0;
    let c2 = 3.0 * de - h * (2.0 * v0 + v1);
    let c3 = h * (v0 + v1) - 2.0 * de;
    let b = bounds(p, r);
    // the Bernstein hull inside both bounds: no crossing (events.rs)
    let third = 1.0 / real(3.0);
    let p1 = e0 + h * v0 * third;
    let p2 = e1 - h * v1 * third;
    let hull_lo = min(min(e0, e1), min(p1, p2));
    let hull_up = max(max(e0, e1), max(p1, p2));
    if hull_lo > b.x && hull_up < b.z {
        return vec2<real>(real(NO_CROSSING), real(r));
    }
    let x = first_exit(b.x, b.z, e0, c1, c2, c3);
    let entered = select(b.w, b.y, x.below);
    // refined whatever: lavapipe runs both sides of a branch (skipped where
    // the cubic stays inside: exit_refine)
    let th = exit_refine(x.g);
    return vec2<real>(select(th, x.g.hi, x.g.hi > 1.0), entered);
}

fn crossing_unit(th: real, len: u32) -> u32 {
    let x = floor(th * real(len));
    return select(u32(x), len, x >= real(len));
}

struct Frame {
    b: u32,
    adv: u32,
    h: real,
    omega: real,
    mesh_locked: bool,
    flags: u32,
    end_flags: u32,
    // the shortest sub-leg of the film's near zone (events.rs)
    sub_min: u32,
}

fn segment_regime_in(flags: u32, contact: u32) -> Regime {
    let sn = real((flags >> REGIME_SIGN_NEW_SHIFT) & 3u) - 1.0;
    let so = real((flags >> REGIME_SIGN_OLD_SHIFT) & 3u) - 1.0;
    return Regime(contact, (flags & REGIME_DOUBLE) != 0u, true, sn, so, 0u);
}

fn stage_regime(p: Params, fr: Frame, flags: u32, psi: u32, region: u32, e: real) -> Regime {
    let from_state = region == REGION_FROM_STATE;
    let contact = select(region & 3u, contact_state(p, e), from_state);
    var reg = Regime(contact, psi < p.zone_u, false, 0.0, 0.0, 0u);
    if fr.mesh_locked {
        reg = segment_regime_in(flags, contact);
    }
    reg.film = select(FILM_FORCED | ((region >> 1u) & 6u), 0u, from_state);
    return reg;
}

fn forces_region(p: Params, fr: Frame, flags: u32, psi: u32, mesh: Mesh, region: u32, e: real, v: real) -> Forces {
    return forces_in(p, stage_regime(p, fr, flags, psi, region, e), mesh, e, v);
}

fn rk4_leg(p: Params, fr: Frame, pm: u32, pe: u32, m_half: Mesh, m_end: Mesh, h: real, e: real, v: real, a: real, region: u32) -> vec2<real> {
    let half = 0.5 * h;
    let sixth = h / 6.0;
    let k1 = vec2<real>(v, a);
    let e2 = e + half * k1.x;
    let v2 = v + half * k1.y;
    let k2 = vec2<real>(v2, forces_region(p, fr, fr.flags, pm, m_half, region, e2, v2).accel);
    let e3 = e + half * k2.x;
    let v3 = v + half * k2.y;
    let k3 = vec2<real>(v3, forces_region(p, fr, fr.flags, pm, m_half, region, e3, v3).accel);
    let e4 = e + h * k3.x;
    let v4 = v + h * k3.y;
    let k4 = vec2<real>(v4, forces_region(p, fr, fr.flags, pe, m_end, region, e4, v4).accel);
    return vec2<real>(e + sixth * (k1.x + 2.0 * k2.x + 2.0 * k3.x + k4.x),
                      v + sixth * (k1.y + 2.0 * k2.y + 2.0 * k3.y + k4.y));
}

struct Traj {
    e: real,
    v: real,
    a: real,
    // the step done, in seconds, and the redo target's time
    tau: real,
    tgt_tau: real,
    region: u32,
    // the step done in phase units, the redo target (0: none)
    q: u32,
    tgt: u32,
    next: u32,
    n: u32,
}

fn begin_step(t: ptr<function, Traj>) {
    (*t).q = 0u;
    (*t).tau = 0.0;
    (*t).tgt = 0u;
    (*t).tgt_tau = 0.0;
    (*t).next = 0u;
    (*t).n = 0u;
}

struct LegOut {
    accepted: bool,
    q0: u32,
    q1: u32,
    e0: real,
    v0: real,
    tau0: real,
    h: real,
    f: Forces,
    capped: bool,
    zero_time: bool,
}

// what the legs count: steps that reached CROSSING_CAP, legs of no time
fn count_leg(c: ptr<function, vec2<u32>>, lo: LegOut) {
    *c = *c + vec2<u32>(select(0u, 1u, lo.capped), select(0u, 1u, lo.zero_time));
}

// where a located trial leg ends: the step's end, or a sub-leg's end in the
// film's near zone (events.rs `film_leg_end`)
struct LegEnd {
    q: u32,
    tau: real,
}

fn film_leg_end(p: Params, fr: Frame, t: Traj) -> LegEnd {
    let r = t.region;
    let film = (p.flags & FLAG_FILM) != 0u && (r & 3u) == CONTACT_APART;
    let drive = film && (r & REGION_SAT_DRIVE) == 0u;
    let back = film && (p.flags & FLAG_FILMS_BOTH) != 0u && (r & REGION_SAT_BACK) == 0u;
    let on = drive || back;
    let far = real(NO_BOUND);
    let x_drive = select(far, -(t.e + p.delta_s), drive);
    let x_back = select(far, t.e + p.delta_s + 2.0 * p.b, back);
    let x = select(p.h_min, max(min(x_drive, x_back), p.h_min), on);
    let per_unit = fr.h / real(fr.adv);
    let len = max(FILM_LEG_FRACTION * x / max(abs(t.v), 1e-30), real(fr.sub_min) * per_unit);
    let tau1 = t.tau + len;
    let sub0 = on && tau1 < fr.h;
    let q1 = max(u32(select(0.0, floor(tau1 / per_unit), sub0)), t.q + 1u);
    let sub = sub0 && q1 < fr.adv;
    return LegEnd(select(fr.adv, q1, sub), select(fr.h, tau1, sub));
}

// θ in a leg of a point rel units (frac below one) after its step's start
fn leg_theta(fr: Frame, lo: LegOut, rel: u32, frac: u32) -> real {
    let units = real(rel) + real(frac) * PHASE_SCALE;
    if lo.q0 == 0u && lo.q1 == fr.adv {
        return units / real(fr.adv);
    }
    return min((units / real(fr.adv) * fr.h - lo.tau0) / lo.h, 1.0);
}

fn leg(p: Params, fr: Frame, t: ptr<function, Traj>, located: bool) -> LegOut {
    let q0 = (*t).q;
    let redo = ((*t).next & PENDING) != 0u;
    let stepped = !located || (!redo && (*t).n >= CROSSING_CAP);
    let tau0 = (*t).tau;
    let fe = film_leg_end(p, fr, *t);
    let q1 = select(select(fe.q, fr.adv, stepped), (*t).tgt, redo);
    let tau1 = select(select(fe.tau, fr.h, stepped), (*t).tgt_tau, redo);
    // a switch in place: the forces where it stands, in the region entered
    let sw = redo && q1 == q0;
    let region = select((*t).region, REGION_FROM_STATE, stepped);
    let pm = fr.b + q0 + ((q1 - q0) >> 1u);
    let pe = fr.b + q1;
    let m_half = mesh_at(p, phase_real(pm), fr.omega);
    let m_end = mesh_at(p, phase_real(pe), fr.omega);
    let h = tau1 - tau0;
    var y = rk4_leg(p, fr, pm, pe, m_half, m_end, h, (*t).e, (*t).v, (*t).a, region);
    y = select(y, vec2<real>((*t).e, (*t).v), sw);
    var out: LegOut;
    out.accepted = !sw;
    out.q0 = q0;
    out.q1 = q1;
    out.e0 = (*t).e;
    out.v0 = (*t).v;
    out.tau0 = tau0;
    out.h = h;
    out.capped = located && stepped;
    out.zero_time = !sw && !(h > 0.0);
    var end_region = (*t).region;
    var end_flags = fr.end_flags;
    if redo {
        end_region = (*t).next & ~PENDING;
        end_flags = fr.flags;
    } else if stepped {
        end_region = region_of(p, y.x);
    } else {
        let c = crossing(p, (*t).region, (*t).e, (*t).v, y.x, y.y, h);
        // no crossing where θ* is beyond the leg, or NaN (events.rs)
        if c.x <= 1.0 {
            (*t).n = (*t).n + 1u;
            let entered = u32(c.y);
            let at = tau0 + c.x * h;
            // at the leg's very start: the region switches where it stands
            let qs = select(max(q0 + crossing_unit(c.x, q1 - q0), q0 + 1u), q0, !(at > tau0));
            if qs < q1 {
                out.accepted = false;
                out.zero_time = false;
                (*t).tgt = qs;
                (*t).tgt_tau = select(at, tau0, qs == q0);
                (*t).next = entered | PENDING;
                return out;
            }
            end_region = entered;
        }
    }
    let f = forces_region(p, fr, end_flags, pe, m_end, end_region, y.x, y.y);
    (*t).e = y.x;
    (*t).v = y.y;
    (*t).a = f.accel;
    (*t).region = end_region;
    (*t).q = q1;
    (*t).tau = tau1;
    (*t).tgt = 0u;
    (*t).next = 0u;
    out.f = f;
    return out;
}
