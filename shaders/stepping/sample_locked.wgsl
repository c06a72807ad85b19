// The paper's stepping: twin of src/stepping/sample_locked.rs.

// One RK4 step from (e0, v0) with DTE'' a0 there, its middle and end at
// phases pm and pe.
fn rk4_stages(p: Params, pm: u32, pe: u32, m_half: Mesh, m_end: Mesh, h: real, e0: real, v0: real, a0: real) -> vec2<real> {
    let half = 0.5 * h;
    let sixth = h / 6.0;
    let k1 = vec2<real>(v0, a0);
    let k2 = rhs_at(p, pm, m_half, e0 + half * k1.x, v0 + half * k1.y);
    let k3 = rhs_at(p, pm, m_half, e0 + half * k2.x, v0 + half * k2.y);
    let k4 = rhs_at(p, pe, m_end, e0 + h * k3.x, v0 + h * k3.y);
    return vec2<real>(
        e0 + sixth * (k1.x + 2.0 * k2.x + 2.0 * k3.x + k4.x),
        v0 + sixth * (k1.y + 2.0 * k2.y + 2.0 * k3.y + k4.y),
    );
}

// Counted by the host as `substeps` loop iterations per sample. `a` is DTE''
// at the current state (the first stage); returns the forces at the new one.
// A cycle start inside a step goes to the section ring when `record` (the
// averaging window) and the section is compiled in. With `shadow` the
// Lyapunov shadow takes the same steps, sharing their meshes.
fn rk4_sample(p: Params, sp: Speed, substeps: u32, clock: ptr<function, Clock>, e: ptr<function, real>, v: ptr<function, real>, a: ptr<function, real>, record: bool, row: u32, sec_count: ptr<function, u32>, sh: ptr<function, Shadow>, shadow: bool) -> Forces {
    let h = sp.h;
    var f: Forces;
    var carry = 0u;
    var frac = (*clock).frac;
    var extra = sample_carry(sp, &frac);
    (*clock).frac = frac;
    for (var n = 0u; n < substeps; n++) {
        let inc = substep_advance(sp, substeps, &carry) + extra;
        extra = 0u;
        let psi = (*clock).psi;
        let pm = psi + (inc >> 1u);
        let pe = psi + inc;
        let m_half = mesh_at(p, phase_real(pm), sp.omega_p);
        let m_end = mesh_at(p, phase_real(pe), sp.omega_p);
        let e0 = *e;
        let v0 = *v;
        let x = rk4_stages(p, pm, pe, m_half, m_end, h, e0, v0, *a);
        *e = x.x;
        *v = x.y;
        if LYAPUNOV && shadow {
            let y = rk4_stages(p, pm, pe, m_half, m_end, h, (*sh).e, (*sh).v, (*sh).a);
            (*sh).e = y.x;
            (*sh).v = y.y;
            (*sh).a = forces_at(p, pe, m_end, y.x, y.y).accel;
        }
        (*clock).psi = pe;
        f = forces_at(p, pe, m_end, *e, *v);
        *a = f.accel;
        let wrapped = pe < psi;
        (*clock).cycles = (*clock).cycles + select(0u, 1u, wrapped);
        if POINCARE {
            // (computed whatever `wrapped`: a branch would cost as much)
            let th = real(0u - psi) / real(inc);
            let s = hermite(e0, v0, *e, *v, h, th);
            poincare_add(row, sec_count, s.x, s.y, wrapped && record);
        }
    }
    return f;
}
