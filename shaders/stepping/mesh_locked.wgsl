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
