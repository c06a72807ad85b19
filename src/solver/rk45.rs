//! Adaptive Dormand–Prince 5(4) in f64: the accurate reference the fixed-step
//! paths are checked against.
//!
//! Written here rather than taken from a crate (ode_solvers, for one) because
//! the right-hand side jumps, and an accurate solution must never step across
//! a jump: the stiffness-zone changes and friction reversals sit at phases
//! known ahead of time, and contact/separation are state events. Off-the-shelf
//! steppers offer neither regime-locked stages nor exact landing on both kinds
//! of breakpoint, so the solver here
//! - splits every sample interval at the known phases (zone edges, wrap, the
//!   pitch-point crossings of each pair, `stepping::cuts::reversals`, so the
//!   `fourier30` profile's extra crossings are included),
//! - holds the regime (zone, friction signs, contact state) fixed across each
//!   step, so every stage sees one smooth vector field,
//! - on a contact change inside a step, finds the crossing by regula falsi on
//!   the step length and lands on it, then switches regime,
//! - lands exactly on the 1e-5 s sample grid (no interpolation needed).
//!
//! Tolerance: relative `rtol` (default 1e-9) with absolute floors of rtol
//! times the static deflection for DTE and times deflection x natural
//! frequency for its rate.

use crate::model::physics::{
    CONTACT_APART, CONTACT_BACK, PHASE_SCALE, Regime, contact_point, contact_state, forces,
    forces_in, mesh_at, pair_at,
};
use crate::model::{Params, Speed};
use crate::observe::lyapunov::{Shadow, shadow_finish, shadow_renormalize, shadow_start};
use crate::stepping::events::graze;
use crate::stepping::{Clock, Sampling, StepOut, Stepper, cuts};

pub const DEFAULT_RTOL: f64 = 1e-9;

const C: [f64; 7] = [0.0, 0.2, 0.3, 0.8, 8.0 / 9.0, 1.0, 1.0];
const A: [[f64; 6]; 7] = [
    [0.0; 6],
    [0.2, 0.0, 0.0, 0.0, 0.0, 0.0],
    [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0, 0.0],
    [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0, 0.0],
    [
        19372.0 / 6561.0,
        -25360.0 / 2187.0,
        64448.0 / 6561.0,
        -212.0 / 729.0,
        0.0,
        0.0,
    ],
    [
        9017.0 / 3168.0,
        -355.0 / 33.0,
        46732.0 / 5247.0,
        49.0 / 176.0,
        -5103.0 / 18656.0,
        0.0,
    ],
    [
        35.0 / 384.0,
        0.0,
        500.0 / 1113.0,
        125.0 / 192.0,
        -2187.0 / 6784.0,
        11.0 / 84.0,
    ],
];
/// 5th-order weights minus the embedded 4th-order ones.
const E: [f64; 7] = [
    71.0 / 57600.0,
    0.0,
    -71.0 / 16695.0,
    71.0 / 1920.0,
    -17253.0 / 339200.0,
    22.0 / 525.0,
    -1.0 / 40.0,
];

type Y = nalgebra::Vector2<f64>;

pub struct Rk45 {
    pub dt: f64,
    pub rtol: f64,
    /// phases in [0, 1) where the right-hand side jumps (sorted)
    breaks: Vec<f64>,
    atol: Y,
    h: f64,
    mode: Option<u32>,
    pub steps: u64,
    pub rejected: u64,
    pub events: u64,
    /// steps shortened to a graze
    pub grazes: u64,
    /// the Lyapunov shadow and its own solver (its own steps: an adaptive
    /// solver's steps follow its trajectory), renormalised at the end of a
    /// sample in which a cycle started
    shadow: Option<Box<(Shadow<f64>, Rk45)>>,
}

impl Rk45 {
    pub fn new(p: &Params<f64>, dt: f64, rtol: f64) -> Self {
        let zone = p.zone_u as f64 * PHASE_SCALE;
        let mut breaks = vec![0.0];
        if zone > 0.0 {
            breaks.push(zone);
        }
        breaks.extend(cuts::reversals(p));
        breaks.sort_by(|a, b| a.partial_cmp(b).unwrap());
        breaks.dedup();
        let omega_n = (2.0 * p.k_pair * p.inv_me).sqrt();
        let floor = rtol * p.delta_s.abs().max(1e-9);
        Rk45 {
            dt,
            rtol,
            breaks,
            atol: Y::new(floor, floor * omega_n),
            h: dt,
            mode: None,
            steps: 0,
            rejected: 0,
            events: 0,
            grazes: 0,
            shadow: None,
        }
    }

    fn regime(&self, p: &Params<f64>, psi_mid: f64, omega: f64, contact: u32) -> Regime<f64> {
        let psi = psi_mid - psi_mid.floor();
        let zone = p.zone_u as f64 * PHASE_SCALE;
        let s = contact_point(p, psi);
        let sg = |x: f64| {
            if x > 0.0 {
                1.0
            } else if x < 0.0 {
                -1.0
            } else {
                0.0
            }
        };
        Regime {
            contact,
            double: psi < zone,
            locked: true,
            sign_new: sg(pair_at(p, s, omega).u_s),
            sign_old: sg(pair_at(p, s + p.p_b, omega).u_s),
            film: 0,
        }
    }

    /// One Dormand–Prince step of length h from (tau, y) in a fixed regime;
    /// returns the 5th-order solution and the error estimate.
    #[allow(clippy::too_many_arguments)]
    #[allow(clippy::too_many_arguments)]
    fn try_step(
        p: &Params<f64>,
        reg: &Regime<f64>,
        psi_at: &dyn Fn(f64) -> f64,
        cycle: f64,
        omega: f64,
        tau: f64,
        y: Y,
        h: f64,
    ) -> (Y, Y) {
        // the phase within the segment's own cycle (`cycle`: its start's
        // whole cycles), so a stage at a segment's end on the wrap sees the
        // pairs of the cycle ending there, not the next one's
        let f = |t: f64, y: Y| {
            let psi = psi_at(t) - cycle;
            Y::new(
                y[1],
                forces_in(p, reg, &mesh_at(p, psi, omega), y[0], y[1]).accel,
            )
        };
        let mut k = [Y::zeros(); 7];
        k[0] = f(tau, y);
        for s in 1..7 {
            let mut yi = y;
            for (j, kj) in k.iter().enumerate().take(s) {
                yi += kj * (h * A[s][j]);
            }
            k[s] = f(tau + C[s] * h, yi);
        }
        let mut y5 = y;
        let mut err = Y::zeros();
        for s in 0..7 {
            if s < 6 {
                y5 += k[s] * (h * A[6][s]);
            }
            err += k[s] * (h * E[s]);
        }
        (y5, err)
    }

    fn norm(&self, err: &Y, y0: &Y, y1: &Y) -> f64 {
        let mut s = 0.0;
        for i in 0..2 {
            let sc = self.atol[i] + self.rtol * y0[i].abs().max(y1[i].abs());
            s += (err[i] / sc).powi(2);
        }
        (s / 2.0).sqrt()
    }
}

/// The guard of a contact state: its sign says which side of the flank the
/// state is on (positive: drive contact side of DTE = b).
fn gap_to(p: &Params<f64>, e: f64, mode: u32, target: u32) -> f64 {
    if target == CONTACT_BACK || (mode == CONTACT_BACK && target == CONTACT_APART) {
        e + p.delta_s + 2.0 * p.b
    } else {
        e + p.delta_s
    }
}

impl Stepper<f64> for Rk45 {
    /// A new lane or speed: the contact state is read afresh from the state
    /// (a reused stepper must not carry the previous lane's).
    fn reset(&mut self) {
        self.mode = None;
        self.shadow = None;
    }

    fn shadow_start(
        &mut self,
        p: &Params<f64>,
        _sp: &Speed<f64>,
        _clock: &Clock,
        e: f64,
        v: f64,
        d0: f64,
    ) {
        let solver = Rk45 {
            breaks: self.breaks.clone(),
            mode: None,
            shadow: None,
            ..*self
        };
        self.shadow = Some(Box::new((shadow_start(p, d0, e, v), solver)));
    }

    fn locates_contact(&self) -> bool {
        true
    }

    fn shadow_finish(&mut self, _p: &Params<f64>, e: f64, v: f64) -> Option<f64> {
        self.shadow.take().map(|b| shadow_finish(&b.0, e, v))
    }

    fn sample(&mut self, p: &Params<f64>, sp: &Speed<f64>, at: Sampling<'_, f64>) -> StepOut<f64> {
        let Sampling {
            clock,
            e,
            v,
            section,
            ..
        } = at;
        // a table for one substep: inc_sub is then the whole sample's advance
        debug_assert_eq!(sp.inc_rem, 0, "RK45 needs Speed::new(.., 1)");
        if let Some(mut b) = self.shadow.take() {
            let (sh, solver) = &mut *b;
            let mut c = *clock;
            let at = Sampling {
                clock: &mut c,
                e: &mut sh.e,
                v: &mut sh.v,
                last: false,
                section: &mut |_, _| {},
            };
            solver.sample(p, sp, at);
            let cycles = clock.cycles;
            let at = Sampling {
                clock,
                e,
                v,
                last: false,
                section,
            };
            let out = self.sample(p, sp, at);
            if clock.cycles != cycles {
                shadow_renormalize(sh, *e, *v);
                solver.reset();
            }
            self.shadow = Some(b);
            return out;
        }
        // the continuous phase between the sample's ends, fraction included
        let psi0 = (clock.psi as f64 + clock.frac as f64 * PHASE_SCALE) * PHASE_SCALE;
        let dpsi = (sp.inc_sub as f64 + sp.inc_frac as f64 * PHASE_SCALE) * PHASE_SCALE;
        let dt = self.dt;
        let psi_at = move |t: f64| psi0 + dpsi * t / dt;
        // segment ends: known phase breakpoints inside (0, dt), then dt;
        // true where a cycle starts (the break at ψ = 0)
        let mut ends: Vec<(f64, bool)> = Vec::with_capacity(8);
        for m in 0..=(dpsi.ceil() as i64 + 1) {
            for &b in &self.breaks {
                let t = (b + m as f64 - psi0) / dpsi * dt;
                if t > 0.0 && t < dt * (1.0 - 1e-12) {
                    ends.push((t, b == 0.0));
                }
            }
        }
        ends.sort_by(|a, b| a.0.partial_cmp(&b.0).unwrap());
        // a cycle that starts on the sample's end (a whole number of samples
        // per cycle, 1500 rpm at dt = 1e-5 s): the breaks above leave both
        // ends out, so it is this sample's (it was never reported before:
        // the section, and with it the reference's period, stayed empty)
        let psi1 = psi0 + dpsi;
        let on_end = (psi1 - psi1.round()).abs() < 1e-12 && psi1.round() > psi0;
        ends.push((dt, on_end));
        let mut y = Y::new(*e, *v);
        let mut mode = self.mode.unwrap_or_else(|| contact_state(p, *e));
        let mut tau = 0.0;
        let mut events_here = 0;
        let mut grazes_here = 0;
        for &(end, cycle_start) in &ends {
            while tau < end {
                let mid = 0.5 * (tau + end);
                let reg = self.regime(p, psi_at(mid), sp.omega_p, mode);
                let cycle = psi_at(mid).floor();
                let h_ctrl = self.h;
                let h = h_ctrl.min(end - tau);
                let last = h >= end - tau;
                let (y1, err) = Self::try_step(p, &reg, &psi_at, cycle, sp.omega_p, tau, y, h);
                let en = self.norm(&err, &y, &y1);
                self.steps += 1;
                if !(en <= 1.0) {
                    self.rejected += 1;
                    let fac = if en.is_finite() {
                        (0.9 * en.powf(-0.2)).max(0.2)
                    } else {
                        0.2
                    };
                    self.h = h * fac;
                    if self.h < 1e-14 * dt {
                        // cannot meet the tolerance: let the lane's sanity check see it
                        *e = f64::NAN;
                        return StepOut::at(forces(p, clock.psi, sp.omega_p, *e, *v));
                    }
                    continue;
                }
                // a graze: out of the region and back in within the step,
                // on the step's Hermite: shorten the step to end at the
                // Hermite's deepest point, where the crossing is an event
                let new_mode = contact_state(p, y1[0]);
                if new_mode == mode
                    && grazes_here < 16
                    && let Some(th) = graze(p, mode, y[0], y[1], y1[0], y1[1], h, self.atol[0])
                {
                    grazes_here += 1;
                    self.h = (th * h).max(1e-14 * dt);
                    self.grazes += 1;
                    continue;
                }
                let (y_acc, h_acc, event) = if new_mode != mode && events_here < 64 {
                    events_here += 1;
                    self.events += 1;
                    // land on the flank the state crossed first
                    let target = if mode == CONTACT_APART {
                        new_mode
                    } else {
                        CONTACT_APART
                    };
                    let g = |yy: &Y| gap_to(p, yy[0], mode, target);
                    let g0 = g(&y);
                    let (mut lo, mut hi) = (0.0, h);
                    let (mut glo, mut ghi) = (g0, g(&y1));
                    let mut yhi = y1;
                    let mut side = 0;
                    // where it lands: the bracket's far side, or the point
                    // found on the boundary itself (either side of it)
                    let mut land = None;
                    for _ in 0..60 {
                        let mut t = (lo * ghi - hi * glo) / (ghi - glo);
                        if !(t > lo && t < hi) {
                            t = 0.5 * (lo + hi);
                        }
                        let (yt, _) =
                            Self::try_step(p, &reg, &psi_at, cycle, sp.omega_p, tau, y, t);
                        let gt = g(&yt);
                        if (gt < 0.0) == (g0 < 0.0) && gt != 0.0 {
                            lo = t;
                            glo = gt;
                            if side == -1 {
                                ghi *= 0.5;
                            }
                            side = -1;
                        } else {
                            hi = t;
                            ghi = gt;
                            yhi = yt;
                            if side == 1 {
                                glo *= 0.5;
                            }
                            side = 1;
                        }
                        if gt.abs() <= 1e-6 * self.atol[0] {
                            land = Some((yt, t));
                            break;
                        }
                        if hi - lo <= 1e-13 * dt {
                            break;
                        }
                    }
                    mode = target;
                    let (yl, tl) = land.unwrap_or((yhi, hi));
                    (yl, tl, true)
                } else {
                    mode = new_mode;
                    (y1, h, false)
                };
                y = y_acc;
                if !event && h >= h_ctrl {
                    let grow = if en > 0.0 {
                        (0.9 * en.powf(-0.2)).min(5.0)
                    } else {
                        5.0
                    };
                    self.h = (h * grow).min(dt);
                }
                tau = if last && !event { end } else { tau + h_acc };
            }
            if cycle_start {
                section(y[0], y[1]);
            }
        }
        self.mode = Some(mode);
        *e = y[0];
        *v = y[1];
        clock.advance(sp);
        StepOut::at(forces(p, clock.psi, sp.omega_p, *e, *v))
    }
}
