// The paper's stepping: twin of src/stepping/sample_locked.rs.

// One leg of a substep; a cycle start inside an accepted leg goes to the
// section ring when `record` (only for the instance: `section`).
fn sl_leg(p: Params, fr: Frame, t: ptr<function, Traj>, capped: ptr<function, vec2<u32>>, section: bool, record: bool, row: u32, sec_count: ptr<function, u32>) -> LegOut {
    let lo = leg(p, fr, t, EVENTS == 1u);
    count_leg(capped, lo);
    if POINCARE && section {
        // (computed whatever the wrap: a branch would cost as much)
        let wrapped = fr.b + fr.adv < fr.b;
        let w = 0u - fr.b;
        let th = leg_theta(fr, lo, w, 0u);
        let s = hermite(lo.e0, lo.v0, (*t).e, (*t).v, lo.h, th);
        poincare_add(row, sec_count, s.x, s.y, lo.accepted && wrapped && w > lo.q0 && w <= lo.q1 && record);
    }
    return lo;
}

// The substep a sample-locked trajectory is in: its index in the sample
// (`run.substeps`: between samples), the substeps' carry
// (`substep_advance`), its advance, the cycles at the sample's start, and
// the forces of its last accepted leg.
struct Substep {
    n: u32,
    carry: u32,
    inc: u32,
    c0: u32,
    f: Forces,
}

// A segment starts (Rk4::sample's first stage): DTE'' at the state, in the
// region the trajectory is in; the averaging window's shadow starts at it.
fn sl_segment_start(p: Params, sp: Speed, t: ptr<function, Track>, base: ptr<function, Traj>, sh: ptr<function, Traj>, clock: ptr<function, Clock>, sub: ptr<function, Substep>, sum: ptr<function, real>, in_discard: bool) {
    if !(*t).a_valid {
        (*base).region = region_of(p, (*base).e);
        (*t).a_valid = true;
    }
    let psi = (*clock).psi;
    let fr0 = Frame(psi, 0u, 0.0, sp.omega_p, false, 0u, 0u, 0u);
    (*base).a = forces_region(p, fr0, 0u, psi, mesh_at(p, phase_real(psi), sp.omega_p), (*base).region, (*base).e, (*base).v).accel;
    if LYAPUNOV && !in_discard && !(*t).sh_on {
        *sh = shadow_start((*base).e, (*base).v);
        *sum = 0.0;
        (*sh).region = region_of(p, (*sh).e);
        (*sh).a = forces(p, psi, sp.omega_p, (*sh).e, (*sh).v).accel;
        (*t).sh_on = true;
    }
    (*t).es = (*base).e;
    (*t).vs = (*base).v;
    (*sub).n = run.substeps;
}

// The next substep of the sample begins, the first one from the sample
// clock's fraction (Rk4::sample's substep loop).
fn sl_substep_begin(sp: Speed, t: ptr<function, Track>, base: ptr<function, Traj>, sh: ptr<function, Traj>, clock: ptr<function, Clock>, sub: ptr<function, Substep>) {
    var extra = 0u;
    if (*sub).n == run.substeps {
        var frac = (*clock).frac;
        extra = sample_carry(sp, &frac);
        (*clock).frac = frac;
        (*sub).n = 0u;
        (*sub).carry = 0u;
        (*sub).c0 = (*clock).cycles;
    }
    var carry = (*sub).carry;
    (*sub).inc = substep_advance(sp, run.substeps, &carry) + extra;
    (*sub).carry = carry;
    begin_step(base);
    begin_step(sh);
}

// One iteration of the lane loop: a leg of the instance and one of its
// shadow through their substep (stepped: the whole substep; located: legs
// until it is done, at most LEGS_PER_STEP, counted by the host). A substep
// both finished moves the clock; the sample's last takes sample i (true),
// the forces at its end its peaks in the averaging window. A cycle start
// inside a leg goes to the section ring in the window.
fn sl_leg_step(p: Params, sp: Speed, t: ptr<function, Track>, base: ptr<function, Traj>, sh: ptr<function, Traj>, clock: ptr<function, Clock>, sub: ptr<function, Substep>, acc: ptr<function, Acc>, sec: ptr<function, u32>, sum: ptr<function, real>, capped: ptr<function, vec2<u32>>, i: u32, total: u32, row: u32, inv_wn: real) -> bool {
    if (*sub).n == run.substeps {
        sl_substep_begin(sp, t, base, sh, clock, sub);
    }
    let record = i > run.n_discard;
    let psi = (*clock).psi;
    let inc = (*sub).inc;
    let fr = Frame(psi, inc, sp.h, sp.omega_p, false, 0u, 0u, sp.inc_whole / FILM_LEGS_PER_SAMPLE);
    if (*base).q != inc {
        let lo = sl_leg(p, fr, base, capped, true, record, row, sec);
        if lo.accepted {
            (*sub).f = lo.f;
        }
    }
    let shadow = LYAPUNOV && (*t).sh_on;
    if shadow && (*sh).q != inc {
        _ = sl_leg(p, fr, sh, capped, false, false, row, sec);
    }
    if (*base).q != inc || (shadow && (*sh).q != inc) {
        return false;
    }
    let pe = psi + inc;
    (*clock).psi = pe;
    (*clock).cycles = (*clock).cycles + select(0u, 1u, pe < psi);
    (*sub).n = (*sub).n + 1u;
    if (*sub).n < run.substeps {
        sl_substep_begin(sp, t, base, sh, clock, sub);
        return false;
    }
    if shadow && (*clock).cycles != (*sub).c0 {
        shadow_renormalize(sh, sum, (*base).e, (*base).v, inv_wn);
        (*sh).region = region_of(p, (*sh).e);
        (*sh).a = forces(p, pe, sp.omega_p, (*sh).e, (*sh).v).accel;
    }
    let f = (*sub).f;
    (*t).es = (*base).e;
    (*t).vs = (*base).v;
    (*t).contact = f.contact;
    if record {
        acc_add_peaks(acc, abs(f.f_en), abs(f.f_hn), abs(f.t_mp));
    }
    return true;
}
