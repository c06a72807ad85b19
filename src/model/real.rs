//! The floating-point type the physics is written in.
//!
//! The GPU runs f32 by default and f64 where the adapter allows it; the CPU
//! twins run both so that a test can tell rounding from a physics mismatch.

use bytemuck::Pod;
use num_traits::Float;
use std::fmt::Debug;

/// f32 or f64. Sealed: the GPU buffer structs rely on there being no other
/// implementation (their `Pod` proofs assume 4- or 8-byte reals).
pub trait Real:
    Float + Pod + Default + Debug + Send + Sync + 'static + sealed::Sealed + std::iter::Sum
{
    /// WGSL name of the type, spliced into the shader source.
    const WGSL: &'static str;
    /// f64: the wider polynomial of `film_phi_series`
    const WIDE: bool;
    fn c(x: f64) -> Self;
    fn f64(self) -> f64;
}

impl Real for f32 {
    const WGSL: &'static str = "f32";
    const WIDE: bool = false;
    #[inline(always)]
    fn c(x: f64) -> Self {
        x as f32
    }
    #[inline(always)]
    fn f64(self) -> f64 {
        self as f64
    }
}

impl Real for f64 {
    const WGSL: &'static str = "f64";
    const WIDE: bool = true;
    #[inline(always)]
    fn c(x: f64) -> Self {
        x
    }
    #[inline(always)]
    fn f64(self) -> f64 {
        self
    }
}

mod sealed {
    pub trait Sealed {}
    impl Sealed for f32 {}
    impl Sealed for f64 {}
}
