//! How the state is carried from one sample to the next, CPU twins of
//! shaders/stepping/: the sample clock, the paper's sample-locked RK4, RK4
//! locked to the mesh cycle with its cuts, and the Hermite sampler. (The
//! adaptive reference stepper, RK45, is in `solver`.)

pub mod clock;
pub mod cuts;
pub mod events;
pub mod hermite;
pub mod mesh_locked;
pub mod sample_locked;

pub use clock::Clock;
pub use events::ContactEvents;

use crate::model::physics::{Forces, forces};
use crate::model::{Params, Real, Speed};
use crate::observe::moments::Peaks;

/// What a scheme reports of a sample: the contact state there, the force
/// peaks it takes for this sample interval, and the forces at the sample
/// when it has them anyway (the sample-locked step ends there).
#[derive(Clone, Copy, Debug)]
pub struct StepOut<R> {
    pub contact: u32,
    pub peaks: Peaks<R>,
    pub forces: Option<Forces<R>>,
}

impl<R: Real> StepOut<R> {
    /// A sample at which the scheme evaluated the forces.
    pub fn at(f: Forces<R>) -> Self {
        StepOut {
            contact: f.contact,
            peaks: Peaks::of(&f),
            forces: Some(f),
        }
    }
}

/// `[simulation] stepping`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Stepping {
    /// the paper's: `substeps` RK4 steps per sample, wherever the mesh's
    /// jumps fall
    SampleLocked,
    /// steps that end on the cuts of the mesh cycle, samples by Hermite
    /// interpolation
    MeshLocked,
}

impl Stepping {
    pub fn name(self) -> &'static str {
        match self {
            Stepping::SampleLocked => "sample-locked",
            Stepping::MeshLocked => "mesh-locked",
        }
    }
}

/// What a sample moves of its lane: the clock and the state (e, v); every
/// cycle start passed on the way goes to `section` (its state). `last`:
/// the operating point's last sample (a sweep continues from it).
pub struct Sampling<'a, R> {
    pub clock: &'a mut Clock,
    pub e: &'a mut R,
    pub v: &'a mut R,
    pub last: bool,
    pub section: &'a mut dyn FnMut(R, R),
}

/// Advances the state by one sample interval.
pub trait Stepper<R: Real> {
    /// Moves the lane to the next sample and reports it.
    fn sample(&mut self, p: &Params<R>, sp: &Speed<R>, at: Sampling<'_, R>) -> StepOut<R>;
    /// The forces at the last sample (for observers that want them, such as
    /// `trace`), in the regime the scheme integrated it in.
    fn sample_forces(&self, p: &Params<R>, sp: &Speed<R>, clock: &Clock, e: R, v: R) -> Forces<R> {
        forces(p, clock.psi, sp.omega_p, e, v)
    }
    /// Called when a lane starts or changes speed (or the state was set
    /// from outside); drops the shadow.
    fn reset(&mut self) {}
    /// Starts the Lyapunov shadow (`observe::lyapunov`) at the start of the
    /// averaging window, offset d0 from the state the scheme integrates
    /// (e, v: the last sample's).
    fn shadow_start(&mut self, p: &Params<R>, sp: &Speed<R>, clock: &Clock, e: R, v: R, d0: R);
    /// Σ ln(|δ|/d0) over the window, at its last sample (e, v); None
    /// without a shadow.
    fn shadow_finish(&mut self, p: &Params<R>, e: R, v: R) -> Option<R>;
    /// What the legs so far (of the instance and its shadow) counted:
    /// steps that reached `events::CROSSING_CAP` and were finished
    /// stepped, legs of no time.
    fn counts(&self) -> events::LegCounts {
        events::LegCounts::default()
    }
    /// Whether the scheme locates contact entry and exit (the default
    /// Lyapunov offset depends on it).
    fn locates_contact(&self) -> bool;
}

/// The fixed-step stepper of a scheme (the speed table must hold the
/// mesh-locked schedule for `MeshLocked`: `Speed::with_cuts`).
pub fn fixed<R: Real>(
    s: Stepping,
    events: ContactEvents,
    dt: f64,
    substeps: u32,
) -> Box<dyn Stepper<R>> {
    match s {
        Stepping::SampleLocked => Box::new(sample_locked::Rk4::new(dt, substeps, events)),
        Stepping::MeshLocked => Box::new(mesh_locked::MeshLocked::new(substeps, events)),
    }
}
