// Steps locked to the mesh cycle: twin of src/stepping/mesh_locked.rs.

// zone and friction signs locked, contact from the state
fn segment_regime(p: Params, flags: u32, e: real) -> Regime {
    let sn = real((flags >> REGIME_SIGN_NEW_SHIFT) & 3u) - 1.0;
    let so = real((flags >> REGIME_SIGN_OLD_SHIFT) & 3u) - 1.0;
    return Regime(contact_state(p, e), (flags & REGIME_DOUBLE) != 0u, true, sn, so);
}

fn forces_locked(p: Params, flags: u32, psi: u32, omega: real, e: real, v: real) -> Forces {
    return forces_in(p, segment_regime(p, flags, e), mesh_at(p, phase_real(psi), omega), e, v);
}

struct Step {
    e: real,
    v: real,
    f: Forces,
}

// the mesh at a step's middle and end: shared by an instance and its shadow
struct StepMeshes {
    half: Mesh,
    end: Mesh,
}

fn step_meshes(p: Params, omega: real, b: u32, adv: u32) -> StepMeshes {
    return StepMeshes(mesh_at(p, phase_real(b + (adv >> 1u)), omega), mesh_at(p, phase_real(b + adv), omega));
}

// the end forces in `end_flags`: the next segment's at a step ending on a cut
fn rk4_step_in(p: Params, flags: u32, end_flags: u32, omega: real, b: u32, adv: u32, h: real, e: real, v: real, a: real) -> Step {
    return rk4_step_mesh(p, flags, end_flags, step_meshes(p, omega, b, adv), h, e, v, a);
}

fn rk4_step_mesh(p: Params, flags: u32, end_flags: u32, m: StepMeshes, h: real, e: real, v: real, a: real) -> Step {
    let half = 0.5 * h;
    let sixth = h / 6.0;
    let k1 = vec2<real>(v, a);
    let e2 = e + half * k1.x;
    let v2 = v + half * k1.y;
    let k2 = vec2<real>(v2, forces_in(p, segment_regime(p, flags, e2), m.half, e2, v2).accel);
    let e3 = e + half * k2.x;
    let v3 = v + half * k2.y;
    let k3 = vec2<real>(v3, forces_in(p, segment_regime(p, flags, e3), m.half, e3, v3).accel);
    let e4 = e + h * k3.x;
    let v4 = v + h * k3.y;
    let k4 = vec2<real>(v4, forces_in(p, segment_regime(p, flags, e4), m.end, e4, v4).accel);
    let e1 = e + sixth * (k1.x + 2.0 * k2.x + 2.0 * k3.x + k4.x);
    let v1 = v + sixth * (k1.y + 2.0 * k2.y + 2.0 * k3.y + k4.y);
    return Step(e1, v1, forces_in(p, segment_regime(p, end_flags, e1), m.end, e1, v1));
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
