//! RK4 substeps from the stability bound of MODEL.md §8.

use crate::config::Substeps;
use crate::model::physics::{film_phi, pair_at};
use crate::model::{Options, Params, Physical};

/// RK4's stability limit on the negative real axis (~2.785) and on the
/// imaginary axis (~2.83): the smaller one.
pub const RK4_LIMIT: f64 = 2.78;
/// What `auto` keeps dt_sub·|λ| below: "well inside" the limit, and at the
/// paper's dt = 1e-5 the reference case (0.26) needs one substep as it did.
pub const AUTO_TARGET: f64 = 1.0;

/// dt·|λ| of the stiffest mode (elastic, two pairs) and the strongest damping
/// (mesh or saturated film, both pairs) at one substep.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct Bound {
    pub stiffness: f64,
    pub damping: f64,
}

impl Bound {
    pub fn worst(&self) -> f64 {
        self.stiffness.max(self.damping)
    }
}

pub fn bound(phys: &Physical, opt: &Options, dt: f64) -> Bound {
    let d = phys.derived();
    let p: Params<f64> = Params::new(phys, opt);
    let stiffness = dt * (2.0 * d.k_pair / d.m_e).sqrt();
    let mut c = d.damping;
    if opt.model.has_film() {
        // film damping at saturation, largest over the path of contact
        let mut worst: f64 = 0.0;
        let n = 200;
        for i in 0..=n {
            let s = -0.1 * d.base_pitch
                + (phys.contact_ratio + 0.2) * d.base_pitch * i as f64 / n as f64;
            let pair = pair_at(&p, s, 1.0);
            let h = phys.roughness;
            let lam = p.a / (pair.r_eq * h).sqrt();
            let cf = 3.0 * phys.viscosity * phys.face_width * pair.r_eq.powf(1.5) * film_phi(lam)
                / h.powf(1.5);
            worst = worst.max(cf);
        }
        let pairs = if phys.contact_ratio > 1.0 { 2.0 } else { 1.0 };
        c = c.max(pairs * worst);
    }
    Bound {
        stiffness,
        damping: dt * c / d.m_e,
    }
}

/// Substeps for one instance, and a warning when an explicit choice breaks
/// the bound.
pub fn choose(b: &Bound, s: Substeps) -> (u32, Option<String>) {
    match s {
        Substeps::Auto => ((b.worst() / AUTO_TARGET).ceil().max(1.0) as u32, None),
        Substeps::Fixed(n) => {
            let r = b.worst() / n as f64;
            let warn = if r > RK4_LIMIT {
                Some(format!(
                    "substeps = {n} is unstable here: dt_sub·|λ| = {r:.2} exceeds RK4's limit {RK4_LIMIT}; expect divergence (\"auto\" would choose {})",
                    (b.worst() / AUTO_TARGET).ceil()
                ))
            } else if r > AUTO_TARGET {
                Some(format!(
                    "substeps = {n} leaves dt_sub·|λ| = {r:.2} above {AUTO_TARGET} (stable but inaccurate); \"auto\" would choose {}",
                    (b.worst() / AUTO_TARGET).ceil()
                ))
            } else {
                None
            };
            (n, warn)
        }
    }
}
