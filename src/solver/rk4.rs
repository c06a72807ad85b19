//! Fixed-step RK4 with substeps, CPU twin of `rk4_sample` in
//! `shaders/integrate.wgsl`.

use super::lane::Stepper;
use crate::model::physics::rhs;
use crate::model::{Params, Real, Speed};

/// One sample interval of RK4 in `substeps` equal steps. The phase is a u32
/// fraction of a cycle advanced by integer increments: exact, wrapped by
/// overflow, identical on CPU and GPU.
pub fn rk4_sample<R: Real>(
    p: &Params<R>,
    sp: &Speed<R>,
    substeps: u32,
    psi: &mut u32,
    e: &mut R,
    v: &mut R,
) {
    let h = sp.h;
    let half = R::c(0.5) * h;
    let sixth = h / R::c(6.0);
    let two = R::c(2.0);
    for _ in 0..substeps {
        let (k1e, k1v) = rhs(p, *psi, sp.omega_p, *e, *v);
        let pm = psi.wrapping_add(sp.inc_half);
        let (k2e, k2v) = rhs(p, pm, sp.omega_p, *e + half * k1e, *v + half * k1v);
        let (k3e, k3v) = rhs(p, pm, sp.omega_p, *e + half * k2e, *v + half * k2v);
        let pe = psi.wrapping_add(sp.inc_sub);
        let (k4e, k4v) = rhs(p, pe, sp.omega_p, *e + h * k3e, *v + h * k3v);
        *e = *e + sixth * (k1e + two * k2e + two * k3e + k4e);
        *v = *v + sixth * (k1v + two * k2v + two * k3v + k4v);
        *psi = pe;
    }
}

/// RK4 as a sample stepper for the lane driver. The speed table must have
/// been built for the same number of substeps (`Speed::new`).
pub struct Rk4 {
    pub dt: f64,
    pub substeps: u32,
}

impl<R: Real> Stepper<R> for Rk4 {
    fn sample(&mut self, p: &Params<R>, sp: &Speed<R>, psi: &mut u32, e: &mut R, v: &mut R) {
        rk4_sample(p, sp, self.substeps, psi, e, v);
    }
}
