//! One lane: an instance walking its operating speeds in order, carrying its
//! state from one to the next, with discard-then-average at each speed. The
//! CPU twin of the kernel's main loop in `shaders/integrate.wgsl`; a grid
//! instance is a lane of one speed.

use crate::model::physics::Forces;
use crate::model::{Params, Real, Speed};
use crate::observe::moments::{
    Acc, Metrics, STATUS_DIVERGED, acc_add_peaks, acc_add_sample, acc_finish, acc_reset,
    acc_start_average, is_sane,
};
use crate::observe::orders::{OrderAcc, orders_add, orders_finish, orders_reset};
use crate::observe::plugins::{self, Seen};
use crate::observe::poincare::{chronological, poincare_add};
use crate::observe::{Diagnostics, lyapunov};
use crate::stepping::{Clock, Sampling, Stepper};

/// State of an instance at a sample: deviation from static equilibrium,
/// its rate, and the sample clock (`stepping::Clock`: phase, the fraction
/// below one phase unit, whole cycles). A lane starts from one and hands
/// back where it ended (`engine::integrate`); a task started from another's
/// end continues its clock, so the two integrate as one (sample-locked).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Start<R> {
    pub e: R,
    pub v: R,
    pub psi: u32,
    pub frac: u32,
    pub cycles: u32,
}

impl<R: Copy> Start<R> {
    /// The same state in another precision (the clock is exact in both).
    pub fn map<S>(&self, f: impl Fn(R) -> S) -> Start<S> {
        Start {
            e: f(self.e),
            v: f(self.v),
            psi: self.psi,
            frac: self.frac,
            cycles: self.cycles,
        }
    }
}

impl<R: Real> Start<R> {
    fn at(e: R, v: R, clock: &Clock) -> Self {
        Start {
            e,
            v,
            psi: clock.psi,
            frac: clock.frac,
            cycles: clock.cycles,
        }
    }
}

/// Samples of one operating point: `discard` thrown away, then `average` reduced.
#[derive(Clone, Copy, Debug)]
pub struct Window {
    pub discard: u32,
    pub average: u32,
}

/// What an observer sees at each averaged sample (for traces).
pub struct Sample<'a, R> {
    pub speed_index: usize,
    /// 1-based within the averaging window
    pub index: u32,
    pub psi: u32,
    pub e: R,
    pub v: R,
    pub forces: &'a Forces<R>,
}

/// An observer of the averaged samples.
pub type Observer<'a, R> = &'a mut dyn FnMut(&Sample<R>);

/// Everything one operating point reports: the moments, the kept section
/// points (oldest first, deviations e and rates) and the order amplitudes.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Point<R> {
    pub m: Metrics<R>,
    pub sections: Vec<[f64; 2]>,
    pub amps: Vec<R>,
    /// Σ ln(|δ|/d0) of the Lyapunov shadow over the averaging window (the
    /// exponent times n_average·dt)
    pub lyap: Option<R>,
    /// the enabled plug-in observers' columns, in registry order
    pub extra: Vec<R>,
}

/// Runs a lane and returns its moments per speed (no other diagnostics);
/// `observe` sees every averaged sample with the forces there.
pub fn run_lane<R: Real, S: Stepper<R> + ?Sized>(
    p: &Params<R>,
    speeds: &[Speed<R>],
    win: Window,
    stepper: &mut S,
    start: Start<R>,
    mut observe: impl FnMut(&Sample<R>),
) -> (Vec<Metrics<R>>, Start<R>) {
    let (pts, end) = run_lane_observed(
        p,
        speeds,
        win,
        &Diagnostics::none(),
        stepper,
        start,
        Some(&mut observe),
    );
    (pts.into_iter().map(|x| x.m).collect(), end)
}

/// Runs a lane with the diagnostics `diag` and returns one `Point` per
/// speed. A lane that diverges reports the point where it did as diverged
/// and the rest as not run (status 0), exactly as the GPU leaves them.
pub fn run_lane_observed<R: Real, S: Stepper<R> + ?Sized>(
    p: &Params<R>,
    speeds: &[Speed<R>],
    win: Window,
    diag: &Diagnostics,
    stepper: &mut S,
    start: Start<R>,
    observe: Option<Observer<R>>,
) -> (Vec<Point<R>>, Start<R>) {
    run_lane_stoppable(p, speeds, win, diag, stepper, start, observe, &|| false)
        .expect("a lane never asked to stop runs to its end")
}

/// Samples between two looks at a lane's stop: the stop comes within a
/// few milliseconds of the CPU's time, and costs nothing beside a sample.
pub const STOP_POLL: u32 = 4096;

/// `run_lane_observed`, asking `stop` every `STOP_POLL` samples; true ends
/// the lane there, `None`. For a window that is long on its own (a trace's,
/// `check`'s reference): the engine's lanes stop between lanes instead.
#[allow(clippy::too_many_arguments)]
pub fn run_lane_stoppable<R: Real, S: Stepper<R> + ?Sized>(
    p: &Params<R>,
    speeds: &[Speed<R>],
    win: Window,
    diag: &Diagnostics,
    stepper: &mut S,
    start: Start<R>,
    mut observe: Option<Observer<R>>,
    stop: &dyn Fn() -> bool,
) -> Option<(Vec<Point<R>>, Start<R>)> {
    let Start { mut e, mut v, .. } = start;
    let mut clock = Clock {
        psi: start.psi,
        frac: start.frac,
        cycles: start.cycles,
    };
    let m = diag.orders_m();
    let mut out = vec![Point::default(); speeds.len()];
    let mut acc = Acc::default();
    let mut ord = vec![OrderAcc::<R>::default(); m.len()];
    let mut ring = vec![[R::zero(); 2]; diag.poincare_points as usize];
    let mut extra = plugins::Running::<R>::new(&diag.observers);
    let total = win.discard + win.average;
    let d0: R = lyapunov::lyap_offset(lyapunov::offset_bits(
        diag.offset(!R::WIDE, stepper.locates_contact()),
    ));
    for (k, sp) in speeds.iter().enumerate() {
        stepper.reset();
        acc_reset(&mut acc, e);
        orders_reset(&mut ord);
        let mut count = 0u32;
        // a new speed clears the clock's fraction (the kernel's rule); the
        // first keeps the start's
        if k > 0 {
            clock.frac = 0;
        }
        for i in 1..=total {
            let averaging = i > win.discard;
            if diag.lyapunov && i == win.discard + 1 {
                stepper.shadow_start(p, sp, &clock, e, v, d0);
            }
            let mut section = |se: R, sv: R| {
                if averaging {
                    poincare_add(&mut ring, &mut count, se, sv);
                }
            };
            let at = Sampling {
                clock: &mut clock,
                e: &mut e,
                v: &mut v,
                last: i == total,
                section: &mut section,
            };
            let so = stepper.sample(p, sp, at);
            if !is_sane(p, e, v) {
                out[k].m.status = STATUS_DIVERGED;
                out[k].m.diverged_sample = i;
                return Some((out, Start::at(e, v, &clock)));
            }
            if i % STOP_POLL == 0 && stop() {
                return None;
            }
            if !averaging {
                acc_start_average(&mut acc, e);
            } else {
                let j = i - win.discard;
                acc_add_sample(&mut acc, p, j, e, so.contact);
                acc_add_peaks(&mut acc, &so.peaks);
                orders_add(&mut ord, &m, j, e - acc.e_ref, clock.cycles, clock.psi);
                if !extra.is_empty() {
                    extra.add(&Seen {
                        index: j,
                        e,
                        v,
                        psi: clock.psi,
                        cycles: clock.cycles,
                        contact: so.contact,
                    });
                }
                if let Some(obs) = observe.as_mut() {
                    let f = so
                        .forces
                        .unwrap_or_else(|| stepper.sample_forces(p, sp, &clock, e, v));
                    obs(&Sample {
                        speed_index: k,
                        index: j,
                        psi: clock.psi,
                        e,
                        v,
                        forces: &f,
                    });
                }
            }
        }
        let mean_s = (acc.tot_e + acc.blk_e) / R::c(win.average as f64);
        out[k] = Point {
            m: acc_finish(&acc, p, win.average),
            sections: chronological(&ring, count),
            amps: orders_finish(&ord, mean_s, win.average),
            extra: extra.finish(win.average),
            lyap: if diag.lyapunov {
                stepper.shadow_finish(p, e, v)
            } else {
                None
            },
        };
    }
    Some((out, Start::at(e, v, &clock)))
}
