//! The physics on the CPU: parameters, the polynomial transcendentals shared
//! with the kernel, and the model of MODEL.md.

pub mod math;
pub mod params;
pub mod physics;
pub mod real;

pub use params::{ContactProfile, Derived, Films, Model, Options, Params, Physical, Speed};
pub use physics::Forces;
pub use real::Real;
