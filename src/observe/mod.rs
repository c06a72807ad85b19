//! What is kept of a trajectory, one observer per diagnostic, each with a
//! WGSL twin of the same name in shaders/observe/: the moments and extremes
//! of MODEL.md §8 (always), the Poincaré section and the mesh-order
//! amplitudes of §10 (`[diagnostics]`, on by default, compiled out of the
//! kernel when off). Each has reset / add / finish, its own columns and its
//! own buffer. Diagnostics beyond these are plug-ins (`plugins`): one file
//! on each side and a line in its registry.

pub mod lyapunov;
pub mod moments;
pub mod orders;
pub mod plugins;
pub mod poincare;

use serde::Serialize;

/// `[diagnostics]`: which observers run beyond the moments.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Diagnostics {
    /// section points kept per operating point (0: no section, no period)
    pub poincare_points: u32,
    /// mesh orders k (4k whole, 0 < k <= 8), as written
    pub harmonics: Vec<f64>,
    /// the largest Lyapunov exponent by a shadow trajectory
    pub lyapunov: bool,
    /// its offset d0 (m); None: the precision's default
    /// (`lyapunov::OFFSET_F32`, `OFFSET_F32_LOCATED`, `OFFSET_F64`)
    pub lyapunov_offset: Option<f64>,
    /// the plug-in observers switched on (`plugins`), by name, in the
    /// config's order (their columns follow the registry's)
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub observers: Vec<String>,
    /// each row's periodic orbit refined by shooting (`orbit`), where the
    /// section found a period
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub orbits: bool,
}

impl Default for Diagnostics {
    fn default() -> Self {
        Diagnostics {
            poincare_points: 64,
            harmonics: vec![0.5, 1.0, 2.0, 3.0],
            lyapunov: false,
            lyapunov_offset: None,
            observers: vec![],
            orbits: false,
        }
    }
}

impl Diagnostics {
    /// None: only the moments.
    pub fn none() -> Self {
        Diagnostics {
            poincare_points: 0,
            harmonics: vec![],
            lyapunov: false,
            lyapunov_offset: None,
            observers: vec![],
            orbits: false,
        }
    }

    /// m = 4k of each order.
    pub fn orders_m(&self) -> Vec<u32> {
        self.harmonics
            .iter()
            .map(|k| (4.0 * k).round() as u32)
            .collect()
    }

    /// d0 of a run in f32 or f64 (m), contact events located or stepped.
    pub fn offset(&self, f32_precision: bool, located: bool) -> f64 {
        self.lyapunov_offset
            .unwrap_or(match (f32_precision, located) {
                (true, false) => lyapunov::OFFSET_F32,
                (true, true) => lyapunov::OFFSET_F32_LOCATED,
                (false, _) => lyapunov::OFFSET_F64,
            })
    }
}

/// An order as the config writes it: 0.5, 1, 2.25.
pub fn order_name(k: f64) -> String {
    format!("{k}")
}
