// Steps locked to the mesh cycle: twin of src/stepping/mesh_locked.rs.

// zone and friction signs locked, contact from the state
fn segment_regime(p: Params, flags: u32, e: real) -> Regime {
    return segment_regime_in(flags, contact_state(p, e));
}

fn forces_locked(p: Params, flags: u32, psi: u32, omega: real, e: real, v: real) -> Forces {
    return forces_in(p, segment_regime(p, flags, e), mesh_at(p, phase_real(psi), omega), e, v);
}

struct Piece {
    k: u32,
    u0: u32,
    end: u32,
    n: u32,
    inc: u32,
    j: u32,
}

// the segment a phase lies in, unrolled (a loop would count against
// lavapipe's loop cap)
fn segment_of(sp: Speed, u: u32) -> u32 {
    var k = 0u;
    k = select(k, 1u, 1u < sp.n_seg && sp.seg_start[1] <= u);
    k = select(k, 2u, 2u < sp.n_seg && sp.seg_start[2] <= u);
    k = select(k, 3u, 3u < sp.n_seg && sp.seg_start[3] <= u);
    k = select(k, 4u, 4u < sp.n_seg && sp.seg_start[4] <= u);
    k = select(k, 5u, 5u < sp.n_seg && sp.seg_start[5] <= u);
    k = select(k, 6u, 6u < sp.n_seg && sp.seg_start[6] <= u);
    k = select(k, 7u, 7u < sp.n_seg && sp.seg_start[7] <= u);
    return k;
}

fn plan_piece(sp: Speed, substeps: u32, u: u32) -> Piece {
    let k = segment_of(sp, u);
    let end = select(0u, sp.seg_start[min(k + 1u, MAX_SEG - 1u)], k + 1u < sp.n_seg);
    let len = end - u;
    var n = sp.seg_steps[k];
    if u != sp.seg_start[k] {
        let steps = real(len) * real(substeps) / real(max(sp.inc_whole, 1u));
        n = max(u32(ceil(steps)), 1u);
    }
    return Piece(k, u, end, n, len / n, 0u);
}

// start phase and advance of the piece's current step
fn piece_step(pc: Piece) -> vec2<u32> {
    let b = pc.u0 + pc.j * pc.inc;
    let adv = select(pc.end - b, pc.inc, pc.j + 1u < pc.n);
    return vec2<u32>(b, adv);
}

// leg_holds of mesh_locked.rs: the leg q0..q1 of a step holds the sample
// rel units (and frac below one) after the step's start
fn leg_holds(q0: u32, q1: u32, rel: u32, frac: u32) -> bool {
    return (q0 == 0u || rel > q0 || (rel == q0 && frac > 0u)) && (rel < q1 || (rel == q1 && frac == 0u));
}

// A segment starts: DTE'' at the state where it is not known (the lane's
// start, a new speed), and the averaging window's shadow at the
// integration's state (ahead of its first sample by less than a step,
// inside a step a crossing split); `next`: the next sample's clock.
fn ml_segment_start(p: Params, sp: Speed, t: ptr<function, Track>, base: ptr<function, Traj>, sh: ptr<function, Traj>, clock: ptr<function, Clock>, next: ptr<function, Clock>, sum: ptr<function, real>, in_discard: bool) {
    if !(*t).a_valid {
        (*base).region = region_of(p, (*base).e);
        (*base).a = forces_locked(p, sp.seg_regime[segment_of(sp, (*t).u)], (*t).u, sp.omega_p, (*base).e, (*base).v).accel;
        (*t).a_valid = true;
        (*t).mk = vec4<real>((*base).e, (*base).v, (*sh).e, (*sh).v);
    }
    if LYAPUNOV && !in_discard && !(*t).sh_on {
        let b = select((*t).u, piece_step((*t).pc).x, (*t).planned);
        *sh = shadow_start((*base).e, (*base).v);
        *sum = 0.0;
        (*sh).region = region_of(p, (*sh).e);
        (*sh).q = (*base).q;
        (*sh).tau = (*base).tau;
        (*sh).a = forces_locked(p, sp.seg_regime[segment_of(sp, b)], b + (*base).q, sp.omega_p, (*sh).e, (*sh).v).accel;
        (*t).sh_on = true;
        (*t).mk = vec4<real>((*base).e, (*base).v, (*sh).e, (*sh).v);
    }
    (*t).es = (*base).e;
    (*t).vs = (*base).v;
    *next = *clock;
    clock_advance(sp, next);
}

// One iteration of the lane loop (MeshLocked::sample's legs, one at a
// time): a leg of the instance and one of its shadow through the piece's
// step; a step both finished moves on to the next. The leg that holds
// sample i reads it off its Hermite interpolant (true: the sample taken;
// cheap: the force peaks are taken at the leg ends, so a sample needs no
// force evaluation).
fn ml_leg_step(p: Params, sp: ptr<function, Speed>, t: ptr<function, Track>, base: ptr<function, Traj>, sh: ptr<function, Traj>, clock: ptr<function, Clock>, next: ptr<function, Clock>, acc: ptr<function, Acc>, sec: ptr<function, u32>, sum: ptr<function, real>, capped: ptr<function, vec2<u32>>, i: u32, total: u32, row: u32, inv_wn: real) -> bool {
    if !(*t).planned {
        (*t).pc = plan_piece(*sp, run.substeps, (*t).u);
        (*t).planned = true;
    }
    let pc = (*t).pc;
    let flags = (*sp).seg_regime[pc.k];
    let ba = piece_step(pc);
    let end_flags = select(flags, (*sp).seg_regime[(pc.k + 1u) % (*sp).n_seg], pc.j + 1u == pc.n);
    let fr = Frame(ba.x, ba.y, real(ba.y) * (*sp).h_unit, (*sp).omega_p, true, flags, end_flags, (*sp).inc_whole / FILM_LEGS_PER_SAMPLE);
    // the sample is ahead of the step's start by less than a cycle
    let rel = (*next).psi - ba.x;
    var keep = false;
    var took = false;
    if (*base).q != ba.y {
        let lo = leg(p, fr, base, EVENTS == 1u);
        count_leg(capped, lo);
        let holds = lo.accepted && leg_holds(lo.q0, lo.q1, rel, (*next).frac);
        keep = holds && i == total;
        if holds {
            let th = leg_theta(fr, lo, rel, (*next).frac);
            let x = hermite(lo.e0, lo.v0, (*base).e, (*base).v, lo.h, th);
            (*t).es = x.x;
            (*t).vs = x.y;
            (*t).contact = contact_state(p, x.x);
            *clock = *next;
            clock_advance(*sp, next);
            took = true;
        }
        // a leg's end belongs to the interval of the next sample after it:
        // averaged or not
        let averaged = select(i > run.n_discard, i >= run.n_discard && i < total, holds);
        if lo.accepted && !keep && averaged {
            acc_add_peaks(acc, abs(lo.f.f_en), abs(lo.f.f_hn), abs(lo.f.t_mp));
        }
        if POINCARE {
            let cycle_start = lo.accepted && !keep && lo.q1 == ba.y && pc.j + 1u == pc.n && pc.end == 0u;
            poincare_add(row, sec, (*base).e, (*base).v, cycle_start && averaged);
        }
    }
    let shadow = LYAPUNOV && (*t).sh_on;
    if shadow && !keep && (*sh).q != ba.y {
        // the shadow takes the instance's step, its own legs
        let lo = leg(p, fr, sh, EVENTS == 1u);
        count_leg(capped, lo);
    }
    if !keep && (*base).q == ba.y && (!shadow || (*sh).q == ba.y) {
        (*t).pc.j = pc.j + 1u;
        begin_step(base);
        begin_step(sh);
        if pc.j + 1u == pc.n {
            (*t).u = pc.end;
            (*t).planned = false;
            (*t).cyc = (*t).cyc + select(0u, 1u, pc.end == 0u);
            if shadow && pc.end == 0u {
                shadow_renormalize(sh, sum, (*base).e, (*base).v, inv_wn);
                (*sh).region = region_of(p, (*sh).e);
                (*sh).a = forces_locked(p, end_flags, 0u, (*sp).omega_p, (*sh).e, (*sh).v).accel;
            }
        }
        (*t).mk = vec4<real>((*base).e, (*base).v, (*sh).e, (*sh).v);
    }
    return took;
}
