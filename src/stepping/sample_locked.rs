//! The paper's stepping (MODEL.md §8): fixed-step RK4 with `substeps` equal
//! steps per sample interval, wherever the mesh's jumps fall. CPU twin of
//! shaders/stepping/sample_locked.wgsl.

use super::clock::Clock;
use super::hermite::hermite;
use super::{StepOut, Stepper};
use crate::model::physics::{Forces, Mesh, forces, forces_at, mesh_at, phase_real, rhs_at};
use crate::model::{Params, Real, Speed};
use crate::observe::lyapunov::{Shadow, shadow_finish, shadow_renormalize, shadow_start};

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
/// the Hermite interpolant at the wrap, goes to `section`. A Lyapunov
/// `shadow` takes the same steps, sharing their meshes.
#[allow(clippy::too_many_arguments)]
pub fn rk4_sample<R: Real>(
    p: &Params<R>,
    sp: &Speed<R>,
    substeps: u32,
    clock: &mut Clock,
    e: &mut R,
    v: &mut R,
    a: &mut R,
    mut shadow: Option<&mut Shadow<R>>,
    section: &mut dyn FnMut(R, R),
) -> Forces<R> {
    let h = sp.h;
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
        let (e0, v0) = (*e, *v);
        (*e, *v) = rk4_stages(p, pm, pe, &m_half, &m_end, h, e0, v0, *a);
        if let Some(sh) = shadow.as_deref_mut() {
            let sa =
                sh.a.unwrap_or_else(|| forces(p, psi, sp.omega_p, sh.e, sh.v).accel);
            (sh.e, sh.v) = rk4_stages(p, pm, pe, &m_half, &m_end, h, sh.e, sh.v, sa);
            sh.a = Some(forces_at(p, pe, &m_end, sh.e, sh.v).accel);
        }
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

/// One RK4 step from (e0, v0) with DTE'' a0 there, its middle and end at
/// phases pm and pe.
#[allow(clippy::too_many_arguments)]
pub fn rk4_stages<R: Real>(
    p: &Params<R>,
    pm: u32,
    pe: u32,
    m_half: &Mesh<R>,
    m_end: &Mesh<R>,
    h: R,
    e0: R,
    v0: R,
    a0: R,
) -> (R, R) {
    let half = R::c(0.5) * h;
    let sixth = h / R::c(6.0);
    let two = R::c(2.0);
    let (k1e, k1v) = (v0, a0);
    let (k2e, k2v) = rhs_at(p, pm, m_half, e0 + half * k1e, v0 + half * k1v);
    let (k3e, k3v) = rhs_at(p, pm, m_half, e0 + half * k2e, v0 + half * k2v);
    let (k4e, k4v) = rhs_at(p, pe, m_end, e0 + h * k3e, v0 + h * k3v);
    (
        e0 + sixth * (k1e + two * k2e + two * k3e + k4e),
        v0 + sixth * (k1v + two * k2v + two * k3v + k4v),
    )
}

/// RK4 as a sample stepper for the lane driver. The speed table must have
/// been built for the same number of substeps (`Speed::new`).
pub struct Rk4<R> {
    pub dt: f64,
    pub substeps: u32,
    /// DTE'' at the current state, once known (cleared with the speed)
    accel: Option<R>,
    /// the Lyapunov shadow, renormalised at the end of a sample in which a
    /// cycle started
    shadow: Option<Shadow<R>>,
}

impl<R> Rk4<R> {
    pub fn new(dt: f64, substeps: u32) -> Self {
        Rk4 {
            dt,
            substeps,
            accel: None,
            shadow: None,
        }
    }
}

impl<R: Real> Stepper<R> for Rk4<R> {
    fn reset(&mut self) {
        self.accel = None;
        self.shadow = None;
    }

    fn shadow_start(&mut self, p: &Params<R>, _sp: &Speed<R>, _clock: &Clock, e: R, v: R, d0: R) {
        self.shadow = Some(shadow_start(p, d0, e, v));
    }

    fn shadow_finish(&mut self, _p: &Params<R>, e: R, v: R) -> Option<R> {
        self.shadow.take().map(|sh| shadow_finish(&sh, e, v))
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
        let cycles = clock.cycles;
        let f = rk4_sample(
            p,
            sp,
            self.substeps,
            clock,
            e,
            v,
            &mut a,
            self.shadow.as_mut(),
            section,
        );
        self.accel = Some(a);
        if clock.cycles != cycles
            && let Some(sh) = self.shadow.as_mut()
        {
            shadow_renormalize(sh, *e, *v);
        }
        StepOut::at(f)
    }
}
