//! The CPU drivers: the lane (an instance walking its speeds with its
//! observers) and the adaptive Dormand–Prince RK45 in f64, the reference the
//! fixed-step schemes of `stepping` are checked against.

pub mod lane;
pub mod rk45;

pub use crate::observe::moments::Metrics;
pub use crate::stepping::Stepper;
pub use lane::{Point, Start, Window, run_lane, run_lane_observed, run_lane_stoppable};
