//! The DTE rate over the averaging window: its RMS and its largest
//! magnitude (m/s), the velocity-level counterpart of RDTE and the DTE
//! extremes (what drives the impact and the film's squeeze term). Twin of
//! shaders/observe/plugins/rate.wgsl; on with `[diagnostics] observers =
//! ["rate"]`.

use super::{Plugin, Seen};
use crate::model::Real;

pub struct Rate;

impl<R: Real> Plugin<R> for Rate {
    fn name(&self) -> &'static str {
        "rate"
    }
    fn state_len(&self) -> usize {
        2
    }
    fn columns(&self) -> &'static [&'static str] {
        &["rate_rms", "rate_max"]
    }
    fn reset(&self, s: &mut [R]) {
        s[0] = R::zero();
        s[1] = R::zero();
    }
    fn add(&self, s: &mut [R], x: &Seen<R>) {
        s[0] = s[0] + x.v * x.v;
        s[1] = s[1].max(x.v.abs());
    }
    fn finish(&self, s: &[R], n: u32, out: &mut [R]) {
        out[0] = (s[0] / R::c(n as f64)).sqrt();
        out[1] = s[1];
    }
}
