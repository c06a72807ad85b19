//! What a run's numbers are computed in (issue 30: precision a type).

use crate::config::Precision;

/// What a run's numbers are computed in: the GPU in the config's
/// precision, or the CPU path (f64 RK4 whatever the config says). Commands
/// ask it of the backend they opened (`Arithmetic::of`) rather than each
/// testing "a GPU and precision f32" or comparing the run's words.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Arithmetic {
    GpuF32,
    GpuF64,
    Cpu,
}

impl Arithmetic {
    pub fn of(on_gpu: bool, precision: Precision) -> Self {
        match (on_gpu, precision) {
            (false, _) => Arithmetic::Cpu,
            (true, Precision::F32) => Arithmetic::GpuF32,
            (true, Precision::F64) => Arithmetic::GpuF64,
        }
    }

    /// f32 numbers: rows rounded to f32, the f32 maps' tolerances, the f32
    /// period floor
    pub fn is_f32(self) -> bool {
        self == Arithmetic::GpuF32
    }

    /// The closing line's and the manifest's word for it.
    pub fn label(self) -> &'static str {
        match self {
            Arithmetic::GpuF32 => "f32",
            Arithmetic::GpuF64 => "f64",
            Arithmetic::Cpu => "f64 (CPU RK4)",
        }
    }

    /// What the rows are in, as a checkpoint's identity names it.
    pub fn rows(self) -> &'static str {
        if self.is_f32() { "f32" } else { "f64" }
    }
}

impl serde::Serialize for Arithmetic {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.label())
    }
}
