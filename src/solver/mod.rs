//! Steppers and the lane driver on the CPU: fixed-step RK4 (f32 or f64, the
//! kernel's twin) and adaptive Dormand–Prince RK45 in f64 (the reference).

pub mod lane;
pub mod reduce;
pub mod rk4;
pub mod rk45;

pub use lane::{Start, Stepper, Window, run_lane};
pub use reduce::Metrics;
