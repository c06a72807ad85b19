//! The sample clock, twin of shaders/stepping/clock.wgsl: where an instance
//! is on the mesh cycle at its samples. The phase is a u32 fraction of a
//! cycle (wrapped by overflow, bit-identical on every backend) with a second
//! u32 below it (a 64-bit fixed-point phase, so the mesh never drifts from
//! the sample clock t = n dt), and whole cycles are counted (the mesh-order
//! amplitudes need the cycle modulo 4).

use crate::model::{Real, Speed};

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Clock {
    pub psi: u32,
    /// the phase's fraction below one unit, times 2^32
    pub frac: u32,
    pub cycles: u32,
}

impl Clock {
    pub fn at(psi: u32) -> Self {
        Clock {
            psi,
            frac: 0,
            cycles: 0,
        }
    }

    /// One sample later: the sample's whole advance, plus one unit when its
    /// fraction carries (the total the sample-locked substeps add up to).
    pub fn advance<R: Real>(&mut self, sp: &Speed<R>) {
        let carry = sp.sample_carry(&mut self.frac);
        let (psi, wrapped) = self.psi.overflowing_add(sp.inc_whole + carry);
        self.psi = psi;
        self.cycles = self.cycles.wrapping_add(wrapped as u32);
    }
}
