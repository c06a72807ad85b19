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

/// An explicit `substeps` that breaks the bound of one parameter set.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SubstepWarning {
    pub substeps: u32,
    /// dt_sub·|λ| beyond RK4's limit (else only above `AUTO_TARGET`)
    pub unstable: bool,
    /// dt_sub·|λ| at the chosen substeps
    pub ratio: f64,
    /// what `auto` would choose
    pub auto: u32,
}

/// Substeps for one instance, and a warning when an explicit choice breaks
/// the bound.
pub fn choose(b: &Bound, s: Substeps) -> (u32, Option<SubstepWarning>) {
    let auto = (b.worst() / AUTO_TARGET).ceil().max(1.0) as u32;
    match s {
        Substeps::Auto => (auto, None),
        Substeps::Fixed(n) => {
            let ratio = b.worst() / n as f64;
            let warn = (ratio > AUTO_TARGET).then_some(SubstepWarning {
                substeps: n,
                unstable: ratio > RK4_LIMIT,
                ratio,
                auto,
            });
            (n, warn)
        }
    }
}

/// One line per kind of warning (unstable, inaccurate) over the `sets`
/// parameter sets of a run, with how many it concerns and the range of
/// dt_sub·|λ| and of `auto`'s choice: a 64-viscosity grid at one substep
/// says it once, not 64 times.
pub fn summarize(ws: &[SubstepWarning], sets: usize) -> Vec<String> {
    let range = |lo: f64, hi: f64| {
        let (a, b) = (format!("{lo:.2}"), format!("{hi:.2}"));
        if a == b { a } else { format!("{a}–{b}") }
    };
    let mut out = vec![];
    for unstable in [true, false] {
        let of: Vec<&SubstepWarning> = ws.iter().filter(|w| w.unstable == unstable).collect();
        let Some(first) = of.first() else { continue };
        let n = first.substeps;
        let (mut rlo, mut rhi, mut alo, mut ahi) = (f64::INFINITY, 0.0f64, u32::MAX, 0);
        for w in &of {
            rlo = rlo.min(w.ratio);
            rhi = rhi.max(w.ratio);
            alo = alo.min(w.auto);
            ahi = ahi.max(w.auto);
        }
        let r = range(rlo, rhi);
        let auto = if alo == ahi {
            format!("{alo}")
        } else {
            format!("{alo}–{ahi}")
        };
        let share = if sets > 1 {
            format!(" in {} of {sets} parameter sets", of.len())
        } else {
            String::new()
        };
        out.push(if unstable {
            format!(
                "substeps = {n} is unstable{share}: dt_sub·|λ| = {r} exceeds RK4's limit {RK4_LIMIT}; expect divergence (\"auto\" would choose {auto})"
            )
        } else {
            format!(
                "substeps = {n} leaves dt_sub·|λ| = {r} above {AUTO_TARGET} (stable but inaccurate){share}; \"auto\" would choose {auto}"
            )
        });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn w(unstable: bool, ratio: f64, auto: u32) -> SubstepWarning {
        SubstepWarning {
            substeps: 1,
            unstable,
            ratio,
            auto,
        }
    }

    #[test]
    fn warnings_are_one_line_per_kind_with_their_ranges() {
        let ws = [w(false, 1.09, 2), w(false, 2.31, 3), w(true, 3.5, 4)];
        let s = summarize(&ws, 64);
        assert_eq!(s.len(), 2, "{s:?}");
        assert_eq!(
            s[0],
            "substeps = 1 is unstable in 1 of 64 parameter sets: dt_sub·|λ| = 3.50 exceeds RK4's limit 2.78; expect divergence (\"auto\" would choose 4)"
        );
        assert_eq!(
            s[1],
            "substeps = 1 leaves dt_sub·|λ| = 1.09–2.31 above 1 (stable but inaccurate) in 2 of 64 parameter sets; \"auto\" would choose 2–3"
        );
        // one parameter set: no share, the old single message
        assert_eq!(
            summarize(&[w(false, 1.5, 2)], 1),
            [
                "substeps = 1 leaves dt_sub·|λ| = 1.50 above 1 (stable but inaccurate); \"auto\" would choose 2"
            ]
        );
        assert!(summarize(&[], 10).is_empty());
    }

    #[test]
    fn auto_never_warns_and_a_fixed_choice_warns_past_the_target() {
        let b = Bound {
            stiffness: 0.3,
            damping: 2.2,
        };
        assert_eq!(choose(&b, Substeps::Auto), (3, None));
        let (n, warn) = choose(&b, Substeps::Fixed(1));
        assert_eq!(n, 1);
        let warn = warn.unwrap();
        assert!(!warn.unstable && warn.auto == 3 && (warn.ratio - 2.2).abs() < 1e-12);
        assert!(choose(&b, Substeps::Fixed(3)).1.is_none());
        assert!(choose(&b, Substeps::Fixed(1)).1.unwrap().ratio < RK4_LIMIT);
    }
}
