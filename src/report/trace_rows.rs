//! What a trace is made of: its recorded samples, one trace per model, and
//! the plan it followed. Shared by the `trace` command, which makes them,
//! and `report::trace_plots`, which draws them (neither imports the other).

use crate::model::Model;
use crate::model::physics::Forces;
use crate::observe::moments::Metrics;

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Branch {
    Up,
    Down,
}

impl Branch {
    pub fn name(self) -> &'static str {
        match self {
            Branch::Up => "up",
            Branch::Down => "down",
        }
    }
}

/// One recorded sample.
#[derive(Clone, Copy, Debug)]
pub struct TraceRow {
    /// time since the end of the discard at the traced speed (s)
    pub t: f64,
    /// mesh phase as the u32 fraction of a cycle the stepper carries
    pub psi_u: u32,
    /// deviation from static equilibrium, e = DTE − DTE_static (the state)
    pub e: f64,
    pub dte: f64,
    pub dte_rate: f64,
    /// signed drive-flank gap b − DTE
    pub film: f64,
    pub forces: Forces<f64>,
}

impl TraceRow {
    pub fn psi(&self) -> f64 {
        crate::model::physics::phase_real(self.psi_u)
    }
}

/// The trace of one model.
#[derive(Clone, Debug)]
pub struct Trace {
    pub model: Model,
    pub substeps: u32,
    /// speeds walked before the traced one (empty without --branch)
    pub path: Vec<f64>,
    /// metrics of the recorded window (all recorded samples)
    pub window: Metrics<f64>,
    pub rows: Vec<TraceRow>,
    /// what the legs counted on the way and in the window (steps that
    /// reached the crossing cap, legs of no time)
    pub legs: crate::stepping::events::LegCounts,
}

/// What to trace, resolved from the config and the command line.
#[derive(Clone, Debug)]
pub struct Plan {
    pub models: Vec<Model>,
    pub speed: f64,
    pub branch: Option<Branch>,
    /// speeds walked before `speed`, each with discard + average
    pub path: Vec<f64>,
    /// recorded samples at `speed` (after its discard)
    pub samples: u32,
}
