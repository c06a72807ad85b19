// The Lyapunov shadow: twin of src/observe/lyapunov.rs. The schemes step
// it beside the instance (stepping/, integrate.wgsl); this is its
// arithmetic. Its Σ ln(|δ|/d0) goes to the row's slot; the host divides by
// n_average·dt.

@group(0) @binding(12) var<storage, read_write> lyap_sums: array<real>;

// The shadow steps as a `Traj` (stepping/events.wgsl: its state, DTE''
// there and its contact region); its Σ ln(|δ|/d0) so far rides beside it.

// lyapunov::offset: d0, an f32 in the run's uniform
fn lyap_offset() -> real {
    return real(bitcast<f32>(run.d0_bits));
}

// 1 / ω_n = sqrt(m_e / k_m), k_m = ε k_pair
fn inv_omega_n(p: Params) -> real {
    let eps = 1.0 + real(p.zone_u) * PHASE_SCALE;
    return 1.0 / sqrt(p.k_pair * eps * p.inv_me);
}

// the shadow of (e, v): offset d0 in DTE (the caller evaluates DTE'' there,
// in its scheme's regime)
fn shadow_start(e: real, v: real) -> Traj {
    return Traj(e + lyap_offset(), v, 0.0, 0.0, 0.0, 0u, 0u, 0u, 0u, 0u);
}

// through f32 at both precisions (lyapunov.rs)
fn ln_ratio(x: real) -> real {
    return real(log(f32(x)));
}

// |δ| / d0 and δ
fn stretch(she: real, shv: real, e: real, v: real, inv_wn: real) -> vec3<real> {
    let de = she - e;
    let dv = shv - v;
    let dw = dv * inv_wn;
    return vec3<real>(sqrt(de * de + dw * dw) / lyap_offset(), de, dv);
}

fn shadow_renormalize(sh: ptr<function, Traj>, sum: ptr<function, real>, e: real, v: real, inv_wn: real) {
    let r = stretch((*sh).e, (*sh).v, e, v, inv_wn);
    *sum = *sum + ln_ratio(r.x);
    let s = 1.0 / r.x;
    (*sh).e = e + r.y * s;
    (*sh).v = v + r.z * s;
}

fn shadow_finish(sum: real, she: real, shv: real, e: real, v: real, inv_wn: real) -> real {
    return sum + ln_ratio(stretch(she, shv, e, v, inv_wn).x);
}
