//! `[simulation]`: the sampling, stepping and arithmetic of a run.

use super::{Config, Key, read::*};
use crate::model::ContactProfile;
use crate::observe::Diagnostics;
use crate::stepping::{ContactEvents, Stepping};
use toml::Value;

#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    F32,
    F64,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum Substeps {
    Auto,
    Fixed(u32),
}

#[derive(Clone, Debug, serde::Serialize)]
pub struct Simulation {
    pub dt: f64,
    pub discard: u32,
    pub average: u32,
    pub substeps: Substeps,
    pub precision: Precision,
    /// GPU samples per dispatch; None: the largest the loop cap allows
    pub chunk_samples: Option<u32>,
    pub stepping: Stepping,
    /// contact entry and exit located inside each step, or stepped across
    pub contact_events: ContactEvents,
    /// `[diagnostics]`
    pub diag: Diagnostics,
    /// keep every row's section points (`--poincare`), not only its period
    /// and spread. A run's setting, never the file's: a loaded config has
    /// it false, and a command asks for it (`engine::Asks`) on the
    /// settings it passes to the engine, not on the user's config
    pub keep_sections: bool,
    /// keep a periodic row's orbit (its last `period` section points: the
    /// attractor census compares orbits); a run's setting, as above
    pub keep_orbit: bool,
}

impl Simulation {
    /// Samples a speed takes: the discarded ones and the averaged ones (a
    /// valid config keeps the sum within 32 bits).
    pub fn samples_per_point(&self) -> u64 {
        self.discard as u64 + self.average as u64
    }
}

impl Default for Simulation {
    fn default() -> Self {
        Simulation {
            dt: 1e-5,
            discard: 100_000,
            average: 20_000,
            substeps: Substeps::Auto,
            precision: Precision::F32,
            chunk_samples: None,
            stepping: Stepping::MeshLocked,
            contact_events: ContactEvents::Located,
            diag: Diagnostics::default(),
            keep_sections: false,
            keep_orbit: false,
        }
    }
}

pub(super) static KEYS: &[Key<Config>] = keys![Config;
    dt: |at, v, cfg| {
        let x = number(at, v)?;
        if !(x.is_finite() && x > 0.0 && x <= 1e-2) {
            return Err(at.err(format!("{x} is not allowed: the sample interval must be positive and at most 0.01 (s)")));
        }
        cfg.sim.dt = x
    };
    discard: |at, v, cfg| cfg.sim.discard = integer(at, v, 0)?;
    average: |at, v, cfg| cfg.sim.average = integer(at, v, 1)?;
    substeps: |at, v, cfg| {
        cfg.sim.substeps = match v {
            Value::String(s) if s == "auto" => Substeps::Auto,
            Value::Integer(_) => match integer(at, v, 1)? {
                n if n > 1000 => return Err(at.err(format!("{n} is not allowed: substeps must be \"auto\" or a whole number in [1, 1000]"))),
                n => Substeps::Fixed(n),
            },
            _ => return Err(at.err(format!("{} is not allowed: expected \"auto\" or a whole number in [1, 1000]", show(v)))),
        }
    };
    contact_profile: |at, v, cfg| {
        let words = [("exact", ContactProfile::Exact), ("fourier30", ContactProfile::Fourier30)];
        cfg.opt.profile = pick(at, v, &words)?
    };
    precision: |at, v, cfg| {
        cfg.sim.precision = pick(at, v, &[("f32", Precision::F32), ("f64", Precision::F64)])?
    };
    chunk_samples: |at, v, cfg| cfg.sim.chunk_samples = Some(integer(at, v, 1)?);
    stepping: |at, v, cfg| {
        let words = [("sample-locked", Stepping::SampleLocked), ("mesh-locked", Stepping::MeshLocked)];
        cfg.sim.stepping = pick(at, v, &words)?
    };
    contact_events: |at, v, cfg| {
        let words = [("located", ContactEvents::Located), ("stepped", ContactEvents::Stepped)];
        cfg.sim.contact_events = pick(at, v, &words)?
    };
];
