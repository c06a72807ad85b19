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
//! At the end of an operating point the integration is set back to its last
//! sample (the Hermite state at the sample's phase), so that a sweep's next
//! speed starts at the sample clock; there it finishes the segment it is in
//! with steps of the new speed.

use super::clock::Clock;
use super::cuts::{REGIME_DOUBLE, REGIME_SIGN_NEW_SHIFT, REGIME_SIGN_OLD_SHIFT};
use super::hermite::hermite;
use super::{StepOut, Stepper};
use crate::model::physics::{
    Forces, Mesh, PHASE_SCALE, Regime, contact_state, forces_in, mesh_at, phase_real,
};
use crate::model::{Params, Real, Speed};
use crate::observe::lyapunov::{Shadow, shadow_finish, shadow_renormalize, shadow_start};
use crate::observe::moments::Peaks;

/// The regime of segment `flags` at deviation e: zone and friction signs
/// locked, contact from the state.
pub fn segment_regime<R: Real>(p: &Params<R>, flags: u32, e: R) -> Regime<R> {
    let sign = |shift: u32| R::c(((flags >> shift) & 3) as f64 - 1.0);
    Regime {
        contact: contact_state(p, e),
        double: flags & REGIME_DOUBLE != 0,
        locked: true,
        sign_new: sign(REGIME_SIGN_NEW_SHIFT),
        sign_old: sign(REGIME_SIGN_OLD_SHIFT),
    }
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

/// One RK4 step of `adv` phase units (h seconds) from phase `b` in segment
/// `flags`; `a` is DTE'' at the start. Returns (e, v) and the forces at the
/// end in the regime `end_flags`: the segment's own for every stage, the
/// next segment's at a step that ends on a cut, whose end acceleration is
/// the next step's first stage (so a cut costs no extra evaluation).
#[allow(clippy::too_many_arguments)]
pub fn rk4_step_in<R: Real>(
    p: &Params<R>,
    flags: u32,
    end_flags: u32,
    omega: R,
    b: u32,
    adv: u32,
    h: R,
    e: R,
    v: R,
    a: R,
) -> (R, R, Forces<R>) {
    let (m_half, m_end) = step_meshes(p, omega, b, adv);
    rk4_step_mesh(p, flags, end_flags, &m_half, &m_end, h, e, v, a)
}

/// The mesh at a step's middle and end (phase-only: an instance and its
/// Lyapunov shadow share them).
pub fn step_meshes<R: Real>(p: &Params<R>, omega: R, b: u32, adv: u32) -> (Mesh<R>, Mesh<R>) {
    (
        mesh_at(p, phase_real(b.wrapping_add(adv >> 1)), omega),
        mesh_at(p, phase_real(b.wrapping_add(adv)), omega),
    )
}

/// `rk4_step_in` with the step's meshes given.
#[allow(clippy::too_many_arguments)]
pub fn rk4_step_mesh<R: Real>(
    p: &Params<R>,
    flags: u32,
    end_flags: u32,
    m_half: &Mesh<R>,
    m_end: &Mesh<R>,
    h: R,
    e: R,
    v: R,
    a: R,
) -> (R, R, Forces<R>) {
    let half = R::c(0.5) * h;
    let sixth = h / R::c(6.0);
    let two = R::c(2.0);
    let rhs = |m, e: R, v: R| (v, forces_in(p, &segment_regime(p, flags, e), m, e, v).accel);
    let (k1e, k1v) = (v, a);
    let (k2e, k2v) = rhs(m_half, e + half * k1e, v + half * k1v);
    let (k3e, k3v) = rhs(m_half, e + half * k2e, v + half * k2v);
    let (k4e, k4v) = rhs(m_end, e + h * k3e, v + h * k3v);
    let e1 = e + sixth * (k1e + two * k2e + two * k3e + k4e);
    let v1 = v + sixth * (k1v + two * k2v + two * k3v + k4v);
    let f = forces_in(p, &segment_regime(p, end_flags, e1), m_end, e1, v1);
    (e1, v1, f)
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

/// The mesh-locked stepper: the integration state sits on a step boundary,
/// ahead of the last sample by less than a step and never past the next one.
/// A sample's interval (t_{i-1}, t_i] owns the cycle starts and the step
/// ends inside it: the force peaks are taken at the step ends (`Peaks`).
pub struct MeshLocked<R> {
    pub substeps: u32,
    /// integration state: phase, cycles, e, v, and DTE'' there when known
    u: u32,
    cycles: u32,
    e: R,
    v: R,
    a: Option<R>,
    piece: Option<Piece>,
    /// the end of the step that held the last sample: a cycle start there,
    /// the forces there; both in the next sample's interval
    pending_section: Option<(R, R)>,
    pending_peaks: Option<Peaks<R>>,
    /// the regime of the step that held the last sample
    sample_flags: u32,
    /// the lane's state was handed over (false after a reset)
    running: bool,
    /// the Lyapunov shadow, on the integration's step boundaries
    shadow: Option<Shadow<R>>,
    /// its Σ ln at the operating point's last sample
    shadow_sum: Option<R>,
}

impl<R: Real> MeshLocked<R> {
    pub fn new(substeps: u32) -> Self {
        MeshLocked {
            substeps,
            u: 0,
            cycles: 0,
            e: R::zero(),
            v: R::zero(),
            a: None,
            piece: None,
            pending_section: None,
            pending_peaks: None,
            sample_flags: 0,
            running: false,
            shadow: None,
            shadow_sum: None,
        }
    }
}

impl<R: Real> Stepper<R> for MeshLocked<R> {
    fn reset(&mut self) {
        self.running = false;
        self.shadow = None;
        self.shadow_sum = None;
    }

    /// At the integration's boundary state: ahead of the sample by less than
    /// a step (or the sample itself before the first step of a speed).
    fn shadow_start(&mut self, p: &Params<R>, _sp: &Speed<R>, _clock: &Clock, e: R, v: R, d0: R) {
        let (e, v) = if self.running {
            (self.e, self.v)
        } else {
            (e, v)
        };
        self.shadow = Some(shadow_start(p, d0, e, v));
    }

    fn shadow_finish(&mut self, _p: &Params<R>, _e: R, _v: R) -> Option<R> {
        self.shadow_sum.take()
    }

    fn sample_forces(&self, p: &Params<R>, sp: &Speed<R>, clock: &Clock, e: R, v: R) -> Forces<R> {
        forces_locked(p, self.sample_flags, clock.psi, sp.omega_p, e, v)
    }

    fn sample(
        &mut self,
        p: &Params<R>,
        sp: &Speed<R>,
        clock: &mut Clock,
        e: &mut R,
        v: &mut R,
        last: bool,
        section: &mut dyn FnMut(R, R),
    ) -> StepOut<R> {
        debug_assert!(
            sp.n_seg >= 2,
            "a mesh-locked speed needs its schedule (Speed::with_cuts)"
        );
        if !self.running {
            self.u = clock.psi;
            self.cycles = clock.cycles;
            self.e = *e;
            self.v = *v;
            self.a = None;
            self.piece = None;
            self.pending_section = None;
            self.pending_peaks = None;
            self.running = true;
        }
        if let Some((se, sv)) = self.pending_section.take() {
            section(se, sv);
        }
        let mut peaks = self.pending_peaks.take().unwrap_or_default();
        let mut a = match self.a {
            Some(a) => a,
            None => {
                let flags = sp.seg_regime[segment_of(sp, self.u)];
                forces_locked(p, flags, self.u, sp.omega_p, self.e, self.v).accel
            }
        };
        let mut s = *clock;
        s.advance(sp);
        loop {
            let mut pc = self
                .piece
                .unwrap_or_else(|| plan_piece(sp, self.substeps, self.u));
            let flags = sp.seg_regime[pc.k as usize];
            let (b, adv) = pc.step();
            // the sample is ahead of the boundary by less than a cycle
            let rel = s.psi.wrapping_sub(b);
            let holds = rel < adv || (rel == adv && s.frac == 0);
            let end_flags = if pc.j + 1 == pc.n {
                sp.seg_regime[(pc.k as usize + 1) % sp.n_seg as usize]
            } else {
                flags
            };
            let h = R::c(adv as f64) * sp.h_unit;
            let (m_half, m_end) = step_meshes(p, sp.omega_p, b, adv);
            let (e1, v1, f1) =
                rk4_step_mesh(p, flags, end_flags, &m_half, &m_end, h, self.e, self.v, a);
            if holds {
                let th = (R::c(rel as f64) + R::c(s.frac as f64 * PHASE_SCALE)) / R::c(adv as f64);
                let (es, vs) = hermite(self.e, self.v, e1, v1, h, th);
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
                        self.shadow_sum = Some(shadow_finish(&sh, self.e, self.v));
                    }
                    // the next speed starts at this sample
                    self.u = s.psi;
                    self.cycles = s.cycles;
                    self.e = es;
                    self.v = vs;
                    self.a = None;
                    self.piece = None;
                    return out;
                }
                self.pending_peaks = Some(Peaks::of(&f1));
            } else {
                peaks = peaks.max(Peaks::of(&f1));
            }
            if let Some(sh) = self.shadow.as_mut() {
                // the shadow takes the instance's step, in the same regime
                let sa = sh.a.unwrap_or_else(|| {
                    let fl = sp.seg_regime[segment_of(sp, b)];
                    forces_locked(p, fl, b, sp.omega_p, sh.e, sh.v).accel
                });
                let (se, sv, sf) =
                    rk4_step_mesh(p, flags, end_flags, &m_half, &m_end, h, sh.e, sh.v, sa);
                (sh.e, sh.v, sh.a) = (se, sv, Some(sf.accel));
            }
            self.e = e1;
            self.v = v1;
            a = f1.accel;
            pc.j += 1;
            self.piece = Some(pc);
            if pc.j == pc.n {
                self.u = pc.end;
                self.piece = None;
                if pc.end == 0 {
                    self.cycles = self.cycles.wrapping_add(1);
                    if let Some(sh) = self.shadow.as_mut() {
                        shadow_renormalize(sh, self.e, self.v);
                    }
                    if holds {
                        self.pending_section = Some((self.e, self.v));
                    } else {
                        section(self.e, self.v);
                    }
                }
            }
            if holds {
                self.a = Some(a);
                return StepOut {
                    contact: contact_state(p, *e),
                    peaks,
                    forces: None,
                };
            }
        }
    }
}
