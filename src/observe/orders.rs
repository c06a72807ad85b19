//! Mesh-order amplitudes (MODEL.md §10), CPU twin of
//! shaders/observe/orders.wgsl: for each order k of the mesh frequency,
//! amp_k = (2/N) |Σ (e_n − ē) exp(−2πi k f_m t_n)| over the N averaged
//! samples, streamed. The mean is removed exactly afterwards: with
//! S_e = Σ s_n z_n and S_1 = Σ z_n (s = e − e_ref, z_n the order's phasor),
//! Σ (s_n − s̄) z_n = S_e − s̄ S_1.
//!
//! The phasor comes from the phase counters, not from a time: k f_m t_n is
//! k times the cycles plus the phase, and orders are multiples of 1/4 (m = 4k
//! a whole number, 1..=32), so one sincos of the quarter-order phase
//! ((cycles mod 4) + ψ) / 4 gives z_{1/4}, five squarings its powers of two,
//! and each order is the product of the powers its m's bits pick (for
//! 0.5, 1, 2, 3: one more product). The rounding of those few products is
//! ~m ulp.

use super::moments::BLOCK;
use crate::model::Real;
use crate::model::math::sincos_2pi;
use crate::model::physics::phase_real;

/// Orders an instance may carry.
pub const MAX_ORDERS: usize = 8;

/// Running sums of one order: Σ s z (re, im) and Σ z (re, im), in blocks of
/// BLOCK samples as the moments are.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct OrderAcc<R> {
    pub tot: [R; 4],
    pub blk: [R; 4],
}

// SAFETY: repr(C), 8 reals of a sealed f32/f64: no padding.
unsafe impl<R: Real> bytemuck::Zeroable for OrderAcc<R> {}
unsafe impl<R: Real> bytemuck::Pod for OrderAcc<R> {}

/// The quarter-order phase (a u32 fraction of a turn) of a sample at phase
/// psi after `cycles` whole cycles: ((cycles mod 4) + ψ) / 4.
pub fn quarter_phase(cycles: u32, psi: u32) -> u32 {
    ((cycles & 3) << 30) | (psi >> 2)
}

/// The quarter-order phasor z_{1/4} = exp(−2πi θ) at the quarter phase θ
/// and its powers of two: `pow2[b]` = z_{1/4}^(2^b), b = 0..5 (only the
/// first `n` are formed: the orders' highest bit).
pub fn phasors<R: Real>(quarter: u32, n: usize) -> [(R, R); 6] {
    let (s, c) = sincos_2pi(phase_real::<R>(quarter));
    let mut p = [(c, -s); 6];
    for b in 1..n.min(6) {
        let (x, y) = p[b - 1];
        p[b] = (x * x - y * y, R::c(2.0) * x * y);
    }
    p
}

/// z_{m/4} from the powers of two.
pub fn order_phasor<R: Real>(pow2: &[(R, R); 6], m: u32) -> (R, R) {
    let mut z = (R::one(), R::zero());
    let mut bits = m;
    while bits != 0 {
        let (x, y) = pow2[bits.trailing_zeros() as usize];
        z = (z.0 * x - z.1 * y, z.0 * y + z.1 * x);
        bits &= bits - 1;
    }
    z
}

pub fn orders_reset<R: Real>(acc: &mut [OrderAcc<R>]) {
    acc.fill(OrderAcc::default());
}

/// Add sample `i` (1-based within the averaging window): s = e − e_ref.
pub fn orders_add<R: Real>(
    acc: &mut [OrderAcc<R>],
    m: &[u32],
    i: u32,
    s: R,
    cycles: u32,
    psi: u32,
) {
    let top = m
        .iter()
        .map(|&x| 32 - x.leading_zeros() as usize)
        .max()
        .unwrap_or(0);
    if top == 0 {
        return;
    }
    let pow2 = phasors::<R>(quarter_phase(cycles, psi), top);
    for (a, &mj) in acc.iter_mut().zip(m) {
        let (zr, zi) = order_phasor(&pow2, mj);
        a.blk[0] = a.blk[0] + s * zr;
        a.blk[1] = a.blk[1] + s * zi;
        a.blk[2] = a.blk[2] + zr;
        a.blk[3] = a.blk[3] + zi;
        if i.is_multiple_of(BLOCK) {
            for q in 0..4 {
                a.tot[q] = a.tot[q] + a.blk[q];
                a.blk[q] = R::zero();
            }
        }
    }
}

/// The amplitudes (m) of an averaging window of n samples whose mean of s
/// is `mean_s`.
pub fn orders_finish<R: Real>(acc: &[OrderAcc<R>], mean_s: R, n: u32) -> Vec<R> {
    let scale = R::c(2.0) / R::c(n as f64);
    acc.iter()
        .map(|a| {
            let re = (a.tot[0] + a.blk[0]) - mean_s * (a.tot[2] + a.blk[2]);
            let im = (a.tot[1] + a.blk[1]) - mean_s * (a.tot[3] + a.blk[3]);
            scale * (re * re + im * im).sqrt()
        })
        .collect()
}
