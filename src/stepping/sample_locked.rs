//! The paper's stepping (MODEL.md §8): fixed-step RK4 with `substeps` equal
//! steps per sample interval, wherever the mesh's jumps fall. CPU twin of
//! shaders/stepping/sample_locked.wgsl. With contact events located
//! (`events`) each substep is taken in legs, a crossing of the contact
//! boundary inside it stepped to.

use super::clock::Clock;
use super::events::{ContactEvents, Frame, LegCounts, Traj, leg, leg_theta, region_of};
use super::hermite::hermite;
use super::{Sampling, StepOut, Stepper};
use crate::model::physics::{Forces, forces};
use crate::model::{Params, Real, Speed};
use crate::observe::lyapunov::{Shadow, shadow_finish, shadow_renormalize, shadow_start};

/// One sample interval of RK4 in `substeps` equal steps; returns the forces
/// at the new state. The phase is a u32 fraction of a cycle advanced by
/// integer increments that add up to the sample's (`Speed`), its fraction
/// below one unit in the clock: exact, wrapped by overflow, identical on CPU
/// and GPU.
///
/// `base.a` is DTE'' at the current state, the first stage: the forces at a
/// step's end are needed anyway (reductions) and are the next step's first
/// stage, so a step costs four force evaluations, not five. The pairs depend
/// only on the phase, and a step meets two phases (the middle, shared by
/// stages 2 and 3, and the end, shared by stage 4 and the end forces).
///
/// A step in which the phase wraps holds a cycle start: its state there,
/// the Hermite interpolant of the leg that holds the wrap, goes to
/// `section`. A Lyapunov `shadow` takes the same steps, locating its own
/// crossings. `counts` counts the steps that reached the crossing cap and
/// the legs of no time.
#[allow(clippy::too_many_arguments)]
pub fn rk4_sample<R: Real>(
    p: &Params<R>,
    sp: &Speed<R>,
    substeps: u32,
    events: ContactEvents,
    clock: &mut Clock,
    base: &mut Traj<R>,
    mut shadow: Option<&mut Traj<R>>,
    section: &mut dyn FnMut(R, R),
    counts: &mut LegCounts,
) -> Forces<R> {
    let located = events == ContactEvents::Located;
    let mut f = Forces::default();
    let mut carry = 0;
    let mut extra = sp.sample_carry(&mut clock.frac);
    for _ in 0..substeps {
        let inc = sp.substep_advance(substeps, &mut carry) + extra;
        extra = 0;
        let psi = clock.psi;
        let pe = psi.wrapping_add(inc);
        let fr = Frame {
            b: psi,
            adv: inc,
            h: sp.h,
            omega: sp.omega_p,
            mesh_locked: false,
            flags: 0,
            end_flags: 0,
            sub_min: sp.inc_whole / super::events::FILM_LEGS_PER_SAMPLE,
        };
        // the wrap is 2^32 - psi units into the step
        let wrapped = pe < psi;
        let w = 0u32.wrapping_sub(psi);
        base.begin_step();
        loop {
            let lo = leg(p, &fr, base, located);
            counts.add(&lo);
            if lo.accepted {
                f = lo.f;
                if wrapped && w > lo.q0 && w <= lo.q1 {
                    let th = leg_theta(&fr, &lo, w, 0);
                    let (es, vs) = hermite(lo.e0, lo.v0, base.e, base.v, lo.h, th);
                    section(es, vs);
                }
            }
            if base.step_done(inc) {
                break;
            }
        }
        if let Some(sh) = shadow.as_deref_mut() {
            sh.begin_step();
            loop {
                counts.add(&leg(p, &fr, sh, located));
                if sh.step_done(inc) {
                    break;
                }
            }
        }
        clock.psi = pe;
        if wrapped {
            clock.cycles = clock.cycles.wrapping_add(1);
        }
    }
    f
}

/// A trajectory where the lane hands it over: its DTE'' and region from
/// the state, unless a stepper carries them.
pub fn traj_at<R: Real>(
    p: &Params<R>,
    sp: &Speed<R>,
    psi: u32,
    e: R,
    v: R,
    known: Option<(R, u32)>,
) -> Traj<R> {
    let (a, region) =
        known.unwrap_or_else(|| (forces(p, psi, sp.omega_p, e, v).accel, region_of(p, e)));
    Traj {
        e,
        v,
        a,
        region,
        ..Traj::default()
    }
}

/// RK4 as a sample stepper for the lane driver. The speed table must have
/// been built for the same number of substeps (`Speed::new`).
pub struct Rk4<R> {
    pub dt: f64,
    pub substeps: u32,
    pub events: ContactEvents,
    /// DTE'' at the current state and its region, once known (cleared with
    /// the speed)
    known: Option<(R, u32)>,
    /// the Lyapunov shadow, renormalised at the end of a sample in which a
    /// cycle started
    shadow: Option<Shadow<R>>,
    counts: LegCounts,
}

impl<R> Rk4<R> {
    pub fn new(dt: f64, substeps: u32, events: ContactEvents) -> Self {
        Rk4 {
            dt,
            substeps,
            events,
            known: None,
            shadow: None,
            counts: LegCounts::default(),
        }
    }
}

impl<R: Real> Stepper<R> for Rk4<R> {
    fn reset(&mut self) {
        self.known = None;
        self.shadow = None;
    }

    fn shadow_start(&mut self, p: &Params<R>, _sp: &Speed<R>, _clock: &Clock, e: R, v: R, d0: R) {
        self.shadow = Some(shadow_start(p, d0, e, v));
    }

    fn locates_contact(&self) -> bool {
        self.events == ContactEvents::Located
    }

    fn shadow_finish(&mut self, _p: &Params<R>, e: R, v: R) -> Option<R> {
        self.shadow.take().map(|sh| shadow_finish(&sh, e, v))
    }

    fn counts(&self) -> LegCounts {
        self.counts
    }

    fn sample(&mut self, p: &Params<R>, sp: &Speed<R>, at: Sampling<'_, R>) -> StepOut<R> {
        let Sampling {
            clock,
            e,
            v,
            section,
            ..
        } = at;
        let mut base = traj_at(p, sp, clock.psi, *e, *v, self.known);
        let mut sh = self
            .shadow
            .map(|s| traj_at(p, sp, clock.psi, s.e, s.v, s.a.map(|a| (a, s.region))));
        let cycles = clock.cycles;
        let f = rk4_sample(
            p,
            sp,
            self.substeps,
            self.events,
            clock,
            &mut base,
            sh.as_mut(),
            section,
            &mut self.counts,
        );
        (*e, *v) = (base.e, base.v);
        self.known = Some((base.a, base.region));
        if let (Some(s), Some(t)) = (self.shadow.as_mut(), sh) {
            (s.e, s.v, s.a, s.region) = (t.e, t.v, Some(t.a), t.region);
            if clock.cycles != cycles {
                shadow_renormalize(s, *e, *v);
            }
        }
        StepOut::at(f)
    }
}
