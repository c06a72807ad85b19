//! The paper's stepping (MODEL.md §8): fixed-step RK4 with `substeps` equal
//! steps per sample interval, wherever the mesh's jumps fall. CPU twin of
//! shaders/stepping/sample_locked.wgsl.

use super::clock::Clock;
use super::hermite::hermite;
use super::{StepOut, Stepper};
use crate::model::physics::{Forces, forces, forces_at, mesh_at, phase_real, rhs_at};
use crate::model::{Params, Real, Speed};

/// One sample interval of RK4 in `substeps` equal steps; returns the forces
/// at the new state. The phase is a u32 fraction of a cycle advanced by
/// integer increments that add up to the sample's (`Speed`), its fraction
/// below one unit in the clock: exact, wrapped by overflow, identical on CPU
/// and GPU.
///
/// `a` is DTE'' at the current state, the first stage: the forces at a step's
/// end are needed anyway (reductions) and are the next step's first stage, so
/// a step costs four force evaluations, not five. The pairs depend only on
/// the phase, and a step meets two phases (the middle, shared by stages 2
/// and 3, and the end, shared by stage 4 and the end forces).
///
/// A step in which the phase wraps holds a cycle start: its state there,
/// the Hermite interpolant at the wrap, goes to `section`.
#[allow(clippy::too_many_arguments)]
pub fn rk4_sample<R: Real>(
    p: &Params<R>,
    sp: &Speed<R>,
    substeps: u32,
    clock: &mut Clock,
    e: &mut R,
    v: &mut R,
    a: &mut R,
    section: &mut dyn FnMut(R, R),
) -> Forces<R> {
    let h = sp.h;
    let half = R::c(0.5) * h;
    let sixth = h / R::c(6.0);
    let two = R::c(2.0);
    let mut f = Forces::default();
    let mut carry = 0;
    let mut extra = sp.sample_carry(&mut clock.frac);
    for _ in 0..substeps {
        let inc = sp.substep_advance(substeps, &mut carry) + extra;
        extra = 0;
        let psi = clock.psi;
        let pm = psi.wrapping_add(inc >> 1);
        let pe = psi.wrapping_add(inc);
        let m_half = mesh_at(p, phase_real(pm), sp.omega_p);
        let m_end = mesh_at(p, phase_real(pe), sp.omega_p);
        let (e0, v0, a0) = (*e, *v, *a);
        let (k1e, k1v) = (v0, a0);
        let (k2e, k2v) = rhs_at(p, pm, &m_half, e0 + half * k1e, v0 + half * k1v);
        let (k3e, k3v) = rhs_at(p, pm, &m_half, e0 + half * k2e, v0 + half * k2v);
        let (k4e, k4v) = rhs_at(p, pe, &m_end, e0 + h * k3e, v0 + h * k3v);
        *e = e0 + sixth * (k1e + two * k2e + two * k3e + k4e);
        *v = v0 + sixth * (k1v + two * k2v + two * k3v + k4v);
        clock.psi = pe;
        f = forces_at(p, pe, &m_end, *e, *v);
        *a = f.accel;
        if pe < psi {
            clock.cycles = clock.cycles.wrapping_add(1);
            // the wrap is at 2^32 - psi of the step's inc units
            let th = R::c(0u32.wrapping_sub(psi) as f64) / R::c(inc as f64);
            let (es, vs) = hermite(e0, v0, *e, *v, h, th);
            section(es, vs);
        }
    }
    f
}

/// RK4 as a sample stepper for the lane driver. The speed table must have
/// been built for the same number of substeps (`Speed::new`).
pub struct Rk4<R> {
    pub dt: f64,
    pub substeps: u32,
    /// DTE'' at the current state, once known (cleared with the speed)
    accel: Option<R>,
}

impl<R> Rk4<R> {
    pub fn new(dt: f64, substeps: u32) -> Self {
        Rk4 {
            dt,
            substeps,
            accel: None,
        }
    }
}

impl<R: Real> Stepper<R> for Rk4<R> {
    fn reset(&mut self) {
        self.accel = None;
    }

    fn sample(
        &mut self,
        p: &Params<R>,
        sp: &Speed<R>,
        clock: &mut Clock,
        e: &mut R,
        v: &mut R,
        _last: bool,
        section: &mut dyn FnMut(R, R),
    ) -> StepOut<R> {
        let mut a = self
            .accel
            .unwrap_or_else(|| forces(p, clock.psi, sp.omega_p, *e, *v).accel);
        let f = rk4_sample(p, sp, self.substeps, clock, e, v, &mut a, section);
        self.accel = Some(a);
        StepOut::at(f)
    }
}
