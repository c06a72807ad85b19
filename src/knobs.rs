//! The settings a run takes from the environment rather than the config: CI's
//! demand for a GPU and the developers' switches. Only the CLI reads the
//! environment (`Knobs::from_env`); below it they are values passed down, so
//! a program that embeds the library (a test, the Python package) says what
//! it wants or takes the defaults, and nothing changes behind its back.

/// See each field for the variable the CLI reads it from.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Knobs {
    /// `GEARLUBE_REQUIRE_GPU=1` (set under CI by scripts/test.sh): a missing
    /// adapter fails `--backend auto` instead of falling back to the CPU,
    /// auto's choice by the work keeps the GPU, `bench` keeps a missing f64
    /// an error
    pub require_gpu: bool,
    /// `GEARLUBE_WORKGROUP`: the integrate kernel's workgroup size, as
    /// given (`gpu::context::workgroup_for` checks it when a GPU opens)
    pub workgroup: Option<String>,
    /// `GEARLUBE_UNSAFE_CHUNK` set: chunks past the loop budget are let
    /// through, for examples/capprobe.rs (which measures the cap) and the
    /// test of the guard that turns a lane the driver stopped short into an
    /// error
    pub unsafe_chunk: bool,
    /// `GEARLUBE_CHUNKED=1`: the kernel as on an adapter without subgroup
    /// operations (`gpu::Gpu::subgroups`, `gpu::Budget::Chunked`): the
    /// refinement unrolled, a dispatch kept under the loop cap by its chunk
    /// alone, so both kernels can be run and compared on one machine (the
    /// same bytes)
    pub chunked: bool,
    /// `GEARLUBE_CHECK_SKEW=key:factor`: `check` runs the GPU with one
    /// parameter skewed (the test that `check` fails on a wrong engine)
    pub check_skew: Option<String>,
}

impl Knobs {
    /// The knobs as the environment sets them.
    pub fn from_env() -> Self {
        Knobs {
            require_gpu: std::env::var("GEARLUBE_REQUIRE_GPU").is_ok_and(|v| v == "1"),
            workgroup: std::env::var("GEARLUBE_WORKGROUP").ok(),
            unsafe_chunk: std::env::var_os("GEARLUBE_UNSAFE_CHUNK").is_some(),
            chunked: std::env::var("GEARLUBE_CHUNKED").is_ok_and(|v| v == "1"),
            check_skew: std::env::var("GEARLUBE_CHECK_SKEW").ok(),
        }
    }
}
