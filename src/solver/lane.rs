//! One lane: an instance walking its operating speeds in order, carrying its
//! state from one to the next, with discard-then-average at each speed. The
//! CPU twin of the kernel's main loop in `shaders/integrate.wgsl`; a grid
//! instance is a lane of one speed.

use super::reduce::{
    Acc, Metrics, STATUS_DIVERGED, acc_add, acc_finish, acc_reset, acc_start_average, is_sane,
};
use crate::model::physics::Forces;
use crate::model::{Params, Real, Speed};

/// Advances the state by one sample interval.
pub trait Stepper<R: Real> {
    /// Returns the forces at the new state.
    fn sample(
        &mut self,
        p: &Params<R>,
        sp: &Speed<R>,
        psi: &mut u32,
        e: &mut R,
        v: &mut R,
    ) -> Forces<R>;
    /// Called when a lane starts or changes speed (or the state was set
    /// from outside).
    fn reset(&mut self) {}
}

/// State of an instance between samples.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Start<R> {
    pub e: R,
    pub v: R,
    pub psi: u32,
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

/// Runs a lane and returns one `Metrics` per speed. A lane that diverges
/// reports the point where it did as diverged and the rest as not run
/// (status 0), exactly as the GPU leaves them.
pub fn run_lane<R: Real, S: Stepper<R>>(
    p: &Params<R>,
    speeds: &[Speed<R>],
    win: Window,
    stepper: &mut S,
    start: Start<R>,
    mut observe: impl FnMut(&Sample<R>),
) -> (Vec<Metrics<R>>, Start<R>) {
    let Start {
        mut e,
        mut v,
        mut psi,
    } = start;
    let mut out = vec![Metrics::default(); speeds.len()];
    let mut acc = Acc::default();
    for (k, sp) in speeds.iter().enumerate() {
        stepper.reset();
        acc_reset(&mut acc, e);
        for i in 1..=win.discard + win.average {
            let f = stepper.sample(p, sp, &mut psi, &mut e, &mut v);
            if !is_sane(p, e, v) {
                out[k].status = STATUS_DIVERGED;
                out[k].diverged_sample = i;
                return (out, Start { e, v, psi });
            }
            if i <= win.discard {
                acc_start_average(&mut acc, e);
            } else {
                let j = i - win.discard;
                acc_add(&mut acc, p, j, e, &f);
                observe(&Sample {
                    speed_index: k,
                    index: j,
                    psi,
                    e,
                    v,
                    forces: &f,
                });
            }
        }
        out[k] = acc_finish(&acc, p, win.average);
    }
    (out, Start { e, v, psi })
}
