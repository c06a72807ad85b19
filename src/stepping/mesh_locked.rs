//! Steps locked to the mesh cycle (MODEL.md §10), CPU twin of
//! shaders/stepping/mesh_locked.wgsl.
//!
//! Each segment between two cuts (`cuts`) is integrated in equal RK4 steps
//! no longer than the sample-locked substep, in the segment's own regime
//! (zone and friction signs), so every cycle is stepped alike and a
//! periodic orbit is periodic in the numbers too. The samples t = n dt
//! (the reductions' clock) fall between steps and are read off the cubic
//! Hermite interpolant of the step that holds them; a cycle start is a step
//! boundary.
//!
//! Integer bookkeeping, so that CPU and GPU take the same steps in every
//! precision: a piece of a segment (the whole segment, or what is left of it
//! after a speed change) of L phase units is integrated in n steps of
//! floor(L / n) units and a last one that takes the remainder (< n units
//! more); a sample's place in its step comes from the phase counters, never
//! from a floating-point time.
//!
//! With contact events located (`events`) a step is taken in legs: a
//! crossing of the contact boundary inside it is found, the step redone to
//! it and continued in the region entered; the samples are read off the
//! Hermite of the leg that holds them.
//!
//! At the end of an operating point the integration is set back to its last
//! sample (the Hermite state at the sample's phase), so that a sweep's next
//! speed starts at the sample clock; there it finishes the segment it is in
//! with steps of the new speed.

use super::clock::Clock;
use super::events::{
    ContactEvents, Frame, LegCounts, LegOut, Traj, leg, leg_theta, region_of, segment_regime_in,
};
use super::hermite::hermite;
use super::{Sampling, StepOut, Stepper};
use crate::model::physics::{Forces, Regime, contact_state, forces_in, mesh_at, phase_real};
use crate::model::{Params, Real, Speed};
use crate::observe::lyapunov::{Shadow, shadow_finish, shadow_renormalize, shadow_start};
use crate::observe::moments::Peaks;

/// The regime of segment `flags` at deviation e: zone and friction signs
/// locked, contact from the state.
pub fn segment_regime<R: Real>(p: &Params<R>, flags: u32, e: R) -> Regime<R> {
    segment_regime_in(flags, contact_state(p, e))
}

/// Forces at a state inside segment `flags`.
pub fn forces_locked<R: Real>(
    p: &Params<R>,
    flags: u32,
    psi: u32,
    omega: R,
    e: R,
    v: R,
) -> Forces<R> {
    let reg = segment_regime(p, flags, e);
    forces_in(p, &reg, &mesh_at(p, phase_real(psi), omega), e, v)
}

/// The segment phase u lies in.
pub fn segment_of<R: Real>(sp: &Speed<R>, u: u32) -> usize {
    let mut k = 0usize;
    for i in 1..sp.n_seg as usize {
        if sp.seg_start[i] <= u {
            k = i;
        }
    }
    k
}

/// The piece of a segment the integration is in.
#[derive(Clone, Copy, Debug, Default)]
pub struct Piece {
    /// segment index
    pub k: u32,
    /// first phase of the piece
    pub u0: u32,
    /// its end: the next cut (0 for the cycle's end)
    pub end: u32,
    pub n: u32,
    /// advance of every step but the last
    pub inc: u32,
    /// steps done
    pub j: u32,
}

/// The piece that starts at phase u: the segment u lies in, whole when u is
/// its cut (its step count from the schedule), else what is left of it in
/// ceil(L / ℓ) steps of the speed's ℓ = I / substeps.
pub fn plan_piece<R: Real>(sp: &Speed<R>, substeps: u32, u: u32) -> Piece {
    let n_seg = sp.n_seg as usize;
    let k = segment_of(sp, u);
    let end = if k + 1 < n_seg {
        sp.seg_start[k + 1]
    } else {
        0
    };
    let len = end.wrapping_sub(u);
    let n = if u == sp.seg_start[k] {
        sp.seg_steps[k]
    } else {
        let steps = R::c(len as f64) * R::c(substeps as f64) / R::c(sp.inc_whole.max(1) as f64);
        steps.ceil().to_u32().unwrap_or(1).max(1)
    };
    Piece {
        k: k as u32,
        u0: u,
        end,
        n,
        inc: len / n,
        j: 0,
    }
}

impl Piece {
    /// Phase at the start of step j and that step's advance.
    pub fn step(&self) -> (u32, u32) {
        let b = self.u0.wrapping_add(self.j * self.inc);
        let adv = if self.j + 1 < self.n {
            self.inc
        } else {
            self.end.wrapping_sub(b)
        };
        (b, adv)
    }
}

/// The mesh-locked stepper: the integration state sits on a step boundary
/// (or, with contact events located, at the crossing a step was redone to),
/// ahead of the last sample by less than a step and never past the next one.
/// A sample's interval (t_{i-1}, t_i] owns the cycle starts and the leg ends
/// inside it: the force peaks are taken at the leg ends (`Peaks`).
pub struct MeshLocked<R> {
    pub substeps: u32,
    pub events: ContactEvents,
    /// integration state: the phase at the step's start, cycles, and the
    /// trajectory inside the step (its DTE'' and region when `known`)
    u: u32,
    cycles: u32,
    base: Traj<R>,
    known: bool,
    piece: Option<Piece>,
    /// the end of the leg that held the last sample: a cycle start there,
    /// the forces there; both in the next sample's interval
    pending_section: Option<(R, R)>,
    pending_peaks: Option<Peaks<R>>,
    /// the regime of the leg that held the last sample
    sample_flags: u32,
    /// the lane's state was handed over (false after a reset)
    running: bool,
    /// the Lyapunov shadow, on the integration's step boundaries, its own
    /// crossings located
    shadow: Option<Shadow<R>>,
    sh: Traj<R>,
    /// instance and shadow where both were last known at one time (the
    /// step's start, or the shadow's): the window's last partial cycle
    mark: [R; 4],
    /// its Σ ln at the operating point's last sample
    shadow_sum: Option<R>,
    /// steps that reached `CROSSING_CAP`, legs of no time
    counts: LegCounts,
    /// told every accepted leg of the instance (`with_leg_hook`)
    hook: Option<LegHook<R>>,
    /// a periodic orbit's window read off its first period (`with_replay`)
    replay: Option<Replay<R>>,
}

/// The legs of a period-N orbit's first N cycles from its fixed point at
/// ψ = 0, handed out again in order for every later period. The map's
/// orbit is periodic in the numbers (every cycle is stepped alike), so
/// each later period would take the same legs from the same states up to
/// the fixed point's residual, which a stable orbit damps: the window's
/// samples, read off these legs, differ from a window integrated through by
/// about that residual (`branches`' stable metrics: each point's window at
/// the cost of one period).
struct Replay<R> {
    cycles: u32,
    /// the cycle count where the recording started
    from: u32,
    /// every leg the instance took (rejected ones too), with its end state
    legs: Vec<(LegOut<R>, Traj<R>)>,
    /// the next leg to hand out, once the first period is recorded
    next: Option<usize>,
}

/// A leg's start (e, ė), end, length (s) and contact region before and
/// after, as the instance takes it: what `branches::shape` reads an orbit's
/// extremes and contact changes off (its Hermite's critical points), which
/// a sample misses between its instants.
pub type LegHook<R> = Box<dyn FnMut(R, R, R, R, R, u32, u32) + Send>;

impl<R: Real> MeshLocked<R> {
    pub fn new(substeps: u32, events: ContactEvents) -> Self {
        MeshLocked {
            substeps,
            events,
            u: 0,
            cycles: 0,
            base: Traj::default(),
            known: false,
            piece: None,
            pending_section: None,
            pending_peaks: None,
            sample_flags: 0,
            running: false,
            shadow: None,
            sh: Traj::default(),
            mark: [R::zero(); 4],
            shadow_sum: None,
            counts: LegCounts::default(),
            hook: None,
            replay: None,
        }
    }

    /// The stepper for the window of a period-`cycles` orbit started at its
    /// fixed point at ψ = 0 (`Replay`): the first period integrated, the
    /// rest read off its legs. No shadow; one speed.
    pub fn with_replay(mut self, cycles: u32) -> Self {
        self.replay = Some(Replay {
            cycles: cycles.max(1),
            from: 0,
            legs: vec![],
            next: None,
        });
        self
    }

    /// The instance's next leg: integrated, or the recorded period's.
    fn base_leg(&mut self, p: &Params<R>, fr: &Frame<R>, located: bool) -> LegOut<R> {
        match self.replay.as_mut() {
            Some(r) => match r.next {
                Some(i) => {
                    let (lo, t) = r.legs[i];
                    r.next = Some((i + 1) % r.legs.len());
                    self.base = t;
                    lo
                }
                None => {
                    let lo = leg(p, fr, &mut self.base, located);
                    r.legs.push((lo, self.base));
                    lo
                }
            },
            None => leg(p, fr, &mut self.base, located),
        }
    }

    /// The stepper, telling `hook` every accepted leg of the instance.
    pub fn with_leg_hook(mut self, hook: LegHook<R>) -> Self {
        self.hook = Some(hook);
        self
    }

    fn mark(&mut self) {
        self.mark = [self.base.e, self.base.v, self.sh.e, self.sh.v];
    }
}

/// Whether a leg q0..q1 of a step holds the sample `rel` phase units (and
/// `frac` below one) after the step's start: a sample exactly at a leg's
/// end belongs to that leg.
pub fn leg_holds(q0: u32, q1: u32, rel: u32, frac: u32) -> bool {
    (q0 == 0 || rel > q0 || (rel == q0 && frac > 0)) && (rel < q1 || (rel == q1 && frac == 0))
}

impl<R: Real> Stepper<R> for MeshLocked<R> {
    fn reset(&mut self) {
        self.running = false;
        self.shadow = None;
        self.shadow_sum = None;
    }

    /// At the integration's state: ahead of the sample by less than a step
    /// (or the sample itself before the first step of a speed), inside a
    /// step when a crossing split it.
    fn shadow_start(&mut self, p: &Params<R>, sp: &Speed<R>, clock: &Clock, e: R, v: R, d0: R) {
        let (e, v) = if self.running {
            (self.base.e, self.base.v)
        } else {
            (e, v)
        };
        let sh = shadow_start(p, d0, e, v);
        let u = if self.running { self.u } else { clock.psi };
        let b = match self.piece {
            Some(pc) => pc.step().0,
            None => u,
        };
        let at = b.wrapping_add(if self.running { self.base.q } else { 0 });
        let fl = sp.seg_regime[segment_of(sp, b)];
        let region = region_of(p, sh.e);
        let a = forces_locked(p, fl, at, sp.omega_p, sh.e, sh.v).accel;
        let (q, tau) = if self.running {
            (self.base.q, self.base.tau)
        } else {
            (0, R::zero())
        };
        self.sh = Traj {
            e: sh.e,
            v: sh.v,
            a,
            region,
            q,
            tau,
            ..Traj::default()
        };
        self.shadow = Some(sh);
        if self.running {
            self.mark();
        }
    }

    fn locates_contact(&self) -> bool {
        self.events == ContactEvents::Located
    }

    fn shadow_finish(&mut self, _p: &Params<R>, _e: R, _v: R) -> Option<R> {
        self.shadow_sum.take()
    }

    /// The model at the sample's state, in its segment's regime (the
    /// sample is a Hermite value, not a state a leg stopped at: its contact
    /// is the state's, not the leg's).
    fn sample_forces(&self, p: &Params<R>, sp: &Speed<R>, clock: &Clock, e: R, v: R) -> Forces<R> {
        forces_locked(p, self.sample_flags, clock.psi, sp.omega_p, e, v)
    }

    fn counts(&self) -> LegCounts {
        self.counts
    }

    fn sample(&mut self, p: &Params<R>, sp: &Speed<R>, at: Sampling<'_, R>) -> StepOut<R> {
        let Sampling {
            clock,
            e,
            v,
            last,
            section,
        } = at;
        debug_assert!(
            sp.n_seg >= 2,
            "a mesh-locked speed needs its schedule (Speed::with_cuts)"
        );
        let located = self.events == ContactEvents::Located;
        if !self.running {
            self.u = clock.psi;
            self.cycles = clock.cycles;
            self.base = Traj {
                e: *e,
                v: *v,
                ..Traj::default()
            };
            self.known = false;
            self.piece = None;
            self.pending_section = None;
            self.pending_peaks = None;
            self.running = true;
            self.mark();
            if let Some(r) = self.replay.as_mut() {
                assert!(
                    clock.psi == 0 && clock.frac == 0 && self.shadow.is_none() && r.next.is_none(),
                    "a replayed window starts at a fixed point at psi = 0, once, with no shadow"
                );
                r.from = self.cycles;
            }
        }
        if let Some((se, sv)) = self.pending_section.take() {
            section(se, sv);
        }
        let mut peaks = self.pending_peaks.take().unwrap_or_default();
        if !self.known {
            let flags = sp.seg_regime[segment_of(sp, self.u)];
            self.base.region = region_of(p, self.base.e);
            self.base.a =
                forces_locked(p, flags, self.u, sp.omega_p, self.base.e, self.base.v).accel;
            self.known = true;
        }
        let mut s = *clock;
        s.advance(sp);
        loop {
            let mut pc = self
                .piece
                .unwrap_or_else(|| plan_piece(sp, self.substeps, self.u));
            self.piece = Some(pc);
            let flags = sp.seg_regime[pc.k as usize];
            let (b, adv) = pc.step();
            let end_flags = if pc.j + 1 == pc.n {
                sp.seg_regime[(pc.k as usize + 1) % sp.n_seg as usize]
            } else {
                flags
            };
            let fr = Frame {
                b,
                adv,
                h: R::c(adv as f64) * sp.h_unit,
                omega: sp.omega_p,
                mesh_locked: true,
                flags,
                end_flags,
                sub_min: sp.inc_whole / super::events::FILM_LEGS_PER_SAMPLE,
            };
            // the sample is ahead of the step's start by less than a cycle
            let rel = s.psi.wrapping_sub(b);
            let mut holds = false;
            if !self.base.step_done(adv) {
                let r0 = self.base.region;
                let lo = self.base_leg(p, &fr, located);
                self.counts.add(&lo);
                if let (true, Some(hk)) = (lo.accepted, self.hook.as_mut()) {
                    hk(
                        lo.e0,
                        lo.v0,
                        self.base.e,
                        self.base.v,
                        lo.h,
                        r0,
                        self.base.region,
                    );
                }
                holds = lo.accepted && leg_holds(lo.q0, lo.q1, rel, s.frac);
                if holds {
                    let th = leg_theta(&fr, &lo, rel, s.frac);
                    let (es, vs) = hermite(lo.e0, lo.v0, self.base.e, self.base.v, lo.h, th);
                    *clock = s;
                    *e = es;
                    *v = vs;
                    self.sample_flags = flags;
                    let out = StepOut {
                        contact: contact_state(p, es),
                        peaks,
                        forces: None,
                    };
                    if last {
                        if let Some(sh) = self.shadow.take() {
                            let [me, mv, se, sv] = self.mark;
                            let at = Shadow { e: se, v: sv, ..sh };
                            self.shadow_sum = Some(shadow_finish(&at, me, mv));
                        }
                        // the next speed starts at this sample
                        self.u = s.psi;
                        self.cycles = s.cycles;
                        self.base = Traj {
                            e: es,
                            v: vs,
                            ..Traj::default()
                        };
                        self.known = false;
                        self.piece = None;
                        self.mark();
                        return out;
                    }
                }
                if lo.accepted {
                    let cycle_start = lo.q1 == adv && pc.j + 1 == pc.n && pc.end == 0;
                    if holds {
                        self.pending_peaks = Some(Peaks::of(&lo.f));
                    } else {
                        peaks = peaks.max(Peaks::of(&lo.f));
                    }
                    if cycle_start {
                        if holds {
                            self.pending_section = Some((self.base.e, self.base.v));
                        } else {
                            section(self.base.e, self.base.v);
                        }
                    }
                }
            }
            if self.shadow.is_some() && !self.sh.step_done(adv) {
                let lo = leg(p, &fr, &mut self.sh, located);
                self.counts.add(&lo);
            }
            let done =
                self.base.step_done(adv) && (self.shadow.is_none() || self.sh.step_done(adv));
            if done {
                pc.j += 1;
                self.piece = Some(pc);
                self.base.begin_step();
                self.sh.begin_step();
                if pc.j == pc.n {
                    self.u = pc.end;
                    self.piece = None;
                    if pc.end == 0 {
                        self.cycles = self.cycles.wrapping_add(1);
                        if let Some(r) = self.replay.as_mut()
                            && r.next.is_none()
                            && self.cycles.wrapping_sub(r.from) == r.cycles
                        {
                            r.next = Some(0);
                        }
                        if let Some(sh) = self.shadow.as_mut() {
                            sh.e = self.sh.e;
                            sh.v = self.sh.v;
                            shadow_renormalize(sh, self.base.e, self.base.v);
                            self.sh.e = sh.e;
                            self.sh.v = sh.v;
                            self.sh.region = region_of(p, sh.e);
                            self.sh.a =
                                forces_locked(p, end_flags, 0, sp.omega_p, sh.e, sh.v).accel;
                        }
                    }
                }
                self.mark();
            }
            if holds {
                return StepOut {
                    contact: contact_state(p, *e),
                    peaks,
                    forces: None,
                };
            }
        }
    }
}
