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

// A trajectory's substep: one leg stepped; located, legs until the step is
// done (at most LEGS_PER_STEP, counted by the host). Its end forces.
fn sl_step(p: Params, fr: Frame, t: ptr<function, Traj>, capped: ptr<function, vec2<u32>>, section: bool, record: bool, row: u32, sec_count: ptr<function, u32>) -> Forces {
    var lo = sl_leg(p, fr, t, capped, section, record, row, sec_count);
    var f = lo.f;
    if EVENTS == 1u {
        loop {
            if (*t).q == fr.adv {
                break;
            }
            lo = sl_leg(p, fr, t, capped, section, record, row, sec_count);
            if lo.accepted {
                f = lo.f;
            }
        }
    }
    return f;
}

// Counted by the host as `substeps` loop iterations per sample (with
// contact events located, each substep's legs too). `base.a` is DTE'' at
// the current state (the first stage); returns the forces at the new one.
// A cycle start inside a step goes to the section ring when `record` (the
// averaging window) and the section is compiled in. With `shadow` the
// Lyapunov shadow takes the same steps, locating its own crossings.
fn rk4_sample(p: Params, sp: Speed, substeps: u32, clock: ptr<function, Clock>, base: ptr<function, Traj>, record: bool, row: u32, sec_count: ptr<function, u32>, sh: ptr<function, Traj>, shadow: bool, capped: ptr<function, vec2<u32>>) -> Forces {
    var f: Forces;
    var carry = 0u;
    var frac = (*clock).frac;
    var extra = sample_carry(sp, &frac);
    (*clock).frac = frac;
    for (var n = 0u; n < substeps; n++) {
        let inc = substep_advance(sp, substeps, &carry) + extra;
        extra = 0u;
        let psi = (*clock).psi;
        let pe = psi + inc;
        let fr = Frame(psi, inc, sp.h, sp.omega_p, false, 0u, 0u, sp.inc_whole / FILM_LEGS_PER_SAMPLE);
        begin_step(base);
        f = sl_step(p, fr, base, capped, true, record, row, sec_count);
        if LYAPUNOV && shadow {
            begin_step(sh);
            _ = sl_step(p, fr, sh, capped, false, false, row, sec_count);
        }
        (*clock).psi = pe;
        (*clock).cycles = (*clock).cycles + select(0u, 1u, pe < psi);
    }
    return f;
}
