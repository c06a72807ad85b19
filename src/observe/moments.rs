//! Moments and extremes of each operating point (MODEL.md §8), the first
//! observer; CPU twin of shaders/observe/moments.wgsl. Nothing of a
//! trajectory is stored: each sample updates a few running sums and
//! extremes.

use crate::model::physics::{CONTACT_APART, CONTACT_BACK, FLAG_FILMS_BOTH, Forces};
use crate::model::{Params, Real};

/// Sums are added in blocks of this many samples and the blocks into the
/// total, so f32 rounding grows with ~(BLOCK + n/BLOCK) rather than n, and the
/// grouping depends only on the sample index (chunking cannot change it).
pub const BLOCK: u32 = 256;

pub const STATUS_NOT_RUN: u32 = 0;
pub const STATUS_OK: u32 = 1;
pub const STATUS_DIVERGED: u32 = 2;

/// Running reductions of one operating point, in deviations e = DTE - DTE_static.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
pub struct Acc<R> {
    pub tot_e: R,
    pub tot_e2: R,
    pub tot_d2: R,
    pub blk_e: R,
    pub blk_e2: R,
    pub blk_d2: R,
    /// e at the previous sample (for ODTE's differences)
    pub e_prev: R,
    /// e at the end of the discard: the sums are of e - e_ref, so the
    /// variance is not the difference of two large numbers where the motion
    /// is small beside its distance from static equilibrium (a film holding
    /// the flanks apart: in f32 that cancellation cost 2e-4 of the std)
    pub e_ref: R,
    pub min_e: R,
    pub max_e: R,
    pub min_film: R,
    pub max_fen: R,
    pub max_fhn: R,
    pub max_torque: R,
    pub n_sep: u32,
    pub n_back: u32,
}

// SAFETY: repr(C), R is f32 or f64 (sealed), 14 reals then 2 u32: no padding
// (the size is a multiple of 8 for f64).
unsafe impl<R: Real> bytemuck::Zeroable for Acc<R> {}
unsafe impl<R: Real> bytemuck::Pod for Acc<R> {}

/// What is reported per operating point (SI units, metres for DTE).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Metrics<R> {
    pub rdte: R,
    pub odte: R,
    pub dte_mean: R,
    pub dte_std: R,
    pub dte_min: R,
    pub dte_max: R,
    pub separated_fraction: R,
    pub back_contact_fraction: R,
    pub min_film: R,
    pub max_fen: R,
    pub max_fhn: R,
    pub max_torque: R,
    pub status: u32,
    /// 1-based sample of this operating point where it diverged, else 0
    pub diverged_sample: u32,
}

// SAFETY: repr(C), R is f32 or f64 (sealed), 12 reals then 2 u32: no padding.
unsafe impl<R: Real> bytemuck::Zeroable for Metrics<R> {}
unsafe impl<R: Real> bytemuck::Pod for Metrics<R> {}

/// Names of the reals of `Metrics`, in the order of `Metrics::reals` (the CSV
/// columns, the checkpoint, the tests' tables).
pub const METRIC_NAMES: [&str; 12] = [
    "rdte",
    "odte",
    "dte_mean",
    "dte_std",
    "dte_min",
    "dte_max",
    "separated_fraction",
    "back_contact_fraction",
    "min_film",
    "max_fen",
    "max_fhn",
    "max_torque",
];

impl<R: Real> Metrics<R> {
    /// The reals in `METRIC_NAMES` order.
    pub fn reals(&self) -> [R; 12] {
        [
            self.rdte,
            self.odte,
            self.dte_mean,
            self.dte_std,
            self.dte_min,
            self.dte_max,
            self.separated_fraction,
            self.back_contact_fraction,
            self.min_film,
            self.max_fen,
            self.max_fhn,
            self.max_torque,
        ]
    }

    /// One real by its `METRIC_NAMES` name.
    pub fn get(&self, name: &str) -> Option<R> {
        let k = METRIC_NAMES.iter().position(|n| *n == name)?;
        Some(self.reals()[k])
    }

    /// The inverse of `reals`.
    pub fn from_reals(x: [R; 12], status: u32, diverged_sample: u32) -> Self {
        Metrics {
            rdte: x[0],
            odte: x[1],
            dte_mean: x[2],
            dte_std: x[3],
            dte_min: x[4],
            dte_max: x[5],
            separated_fraction: x[6],
            back_contact_fraction: x[7],
            min_film: x[8],
            max_fen: x[9],
            max_fhn: x[10],
            max_torque: x[11],
            status,
            diverged_sample,
        }
    }
}

pub fn acc_reset<R: Real>(acc: &mut Acc<R>, e: R) {
    let big = R::max_value();
    *acc = Acc {
        e_prev: e,
        e_ref: e,
        min_e: big,
        max_e: -big,
        min_film: big,
        max_fen: R::zero(),
        max_fhn: R::zero(),
        max_torque: R::zero(),
        ..Acc::default()
    };
}

/// The state at the end of the discard: the first difference reaches back
/// to it, and the sums are taken about it.
pub fn acc_start_average<R: Real>(acc: &mut Acc<R>, e: R) {
    acc.e_prev = e;
    acc.e_ref = e;
}

/// Add sample `i` (1-based within the averaging window) at state e with
/// the forces there: the sample and its force peaks.
pub fn acc_add<R: Real>(acc: &mut Acc<R>, p: &Params<R>, i: u32, e: R, f: &Forces<R>) {
    acc_add_sample(acc, p, i, e, f.contact);
    acc_add_peaks(acc, &Peaks::of(f));
}

/// |F_en|, |F_hn| and |T_mp| at the points a scheme takes the peaks at:
/// the samples (sample-locked), or every step's end (mesh-locked, whose
/// samples are interpolated states: at least one step ends per sample, so
/// the peaks see the force at least as often, without a force evaluation
/// at each sample).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Peaks<R> {
    pub f_en: R,
    pub f_hn: R,
    pub t_mp: R,
}

impl<R: Real> Peaks<R> {
    pub fn of(f: &Forces<R>) -> Self {
        Peaks {
            f_en: f.f_en.abs(),
            f_hn: f.f_hn.abs(),
            t_mp: f.t_mp.abs(),
        }
    }
    pub fn max(self, o: Self) -> Self {
        Peaks {
            f_en: self.f_en.max(o.f_en),
            f_hn: self.f_hn.max(o.f_hn),
            t_mp: self.t_mp.max(o.t_mp),
        }
    }
}

/// The force peaks.
pub fn acc_add_peaks<R: Real>(acc: &mut Acc<R>, pk: &Peaks<R>) {
    acc.max_fen = acc.max_fen.max(pk.f_en);
    acc.max_fhn = acc.max_fhn.max(pk.f_hn);
    acc.max_torque = acc.max_torque.max(pk.t_mp);
}

/// Sample `i` at state e in contact state `contact`: the moments, extremes,
/// counts and the film.
pub fn acc_add_sample<R: Real>(acc: &mut Acc<R>, p: &Params<R>, i: u32, e: R, contact: u32) {
    let d = e - acc.e_prev;
    acc.e_prev = e;
    let s = e - acc.e_ref;
    acc.blk_e = acc.blk_e + s;
    acc.blk_e2 = acc.blk_e2 + s * s;
    acc.blk_d2 = acc.blk_d2 + d * d;
    if i.is_multiple_of(BLOCK) {
        acc.tot_e = acc.tot_e + acc.blk_e;
        acc.tot_e2 = acc.tot_e2 + acc.blk_e2;
        acc.tot_d2 = acc.tot_d2 + acc.blk_d2;
        acc.blk_e = R::zero();
        acc.blk_e2 = R::zero();
        acc.blk_d2 = R::zero();
    }
    acc.min_e = acc.min_e.min(e);
    acc.max_e = acc.max_e.max(e);
    if contact == CONTACT_APART {
        acc.n_sep += 1;
    }
    if contact == CONTACT_BACK {
        acc.n_back += 1;
    }
    let mut film = (-(e + p.delta_s)).max(R::zero());
    if p.flags & FLAG_FILMS_BOTH != 0 {
        film = film.min((e + p.delta_s + R::c(2.0) * p.b).max(R::zero()));
    }
    acc.min_film = acc.min_film.min(film);
}

/// Metrics of an averaging window of n samples.
pub fn acc_finish<R: Real>(acc: &Acc<R>, p: &Params<R>, n: u32) -> Metrics<R> {
    let inv_n = R::one() / R::c(n as f64);
    let m = (acc.tot_e + acc.blk_e) * inv_n;
    let m2 = (acc.tot_e2 + acc.blk_e2) * inv_n;
    let var = (m2 - m * m).max(R::zero());
    let dte_static = p.b + p.delta_s;
    let mean = dte_static + acc.e_ref + m;
    Metrics {
        rdte: (mean * mean + var).sqrt(),
        odte: ((acc.tot_d2 + acc.blk_d2) * inv_n).sqrt(),
        dte_mean: mean,
        dte_std: var.sqrt(),
        dte_min: dte_static + acc.min_e,
        dte_max: dte_static + acc.max_e,
        separated_fraction: R::c(acc.n_sep as f64) * inv_n,
        back_contact_fraction: R::c(acc.n_back as f64) * inv_n,
        min_film: acc.min_film,
        max_fen: acc.max_fen,
        max_fhn: acc.max_fhn,
        max_torque: acc.max_torque,
        status: STATUS_OK,
        diverged_sample: 0,
    }
}

/// |e| within the physical bound and finite (NaN fails every comparison).
pub fn is_sane<R: Real>(p: &Params<R>, e: R, v: R) -> bool {
    e.abs() <= p.diverge_bound && v.abs() < R::max_value()
}
