// The sample clock and the speed table: twin of src/stepping/clock.rs and of
// `Speed` in src/model/params.rs.

struct Speed {
    omega_p: real,
    // RK4 substep length (s)
    h: real,
    // seconds per unit of the u32 phase, 1 / (2^32 f_m)
    h_unit: real,
    inc_sub: u32,
    inc_rem: u32,
    inc_frac: u32,
    inc_whole: u32,
    n_seg: u32,
    seg_start: array<u32, MAX_SEG>,
    seg_steps: array<u32, MAX_SEG>,
    seg_regime: array<u32, MAX_SEG>,
    _pad: u32,
}

struct Clock {
    psi: u32,
    frac: u32,
    cycles: u32,
}

// Speed::sample_carry: the phase's fraction below one unit
fn sample_carry(sp: Speed, frac: ptr<function, u32>) -> u32 {
    let f = *frac + sp.inc_frac;
    let wrapped = f < *frac;
    *frac = f;
    return select(0u, 1u, wrapped);
}

// Speed::substep_advance: substeps add up to the sample's advance
fn substep_advance(sp: Speed, substeps: u32, carry: ptr<function, u32>) -> u32 {
    *carry = *carry + sp.inc_rem;
    let over = *carry >= substeps;
    *carry = select(*carry, *carry - substeps, over);
    return select(sp.inc_sub, sp.inc_sub + 1u, over);
}

// Clock::advance: one sample later
fn clock_advance(sp: Speed, c: ptr<function, Clock>) {
    var frac = (*c).frac;
    let carry = sample_carry(sp, &frac);
    (*c).frac = frac;
    let psi = (*c).psi + sp.inc_whole + carry;
    (*c).cycles = (*c).cycles + select(0u, 1u, psi < (*c).psi);
    (*c).psi = psi;
}
