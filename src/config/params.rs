//! The physical scalars of `[gear]` and `[lubricant]`, each also an axis.

use crate::model::Physical;

/// What a physical scalar may be.
#[derive(Clone, Copy, Debug)]
pub enum Check {
    Positive,
    NonNegative,
    PositiveInteger,
    /// closed interval
    Range(f64, f64),
    /// open interval
    Open(f64, f64),
}

impl Check {
    pub(super) fn ok(self, x: f64) -> bool {
        x.is_finite()
            && match self {
                Check::Positive => x > 0.0,
                Check::NonNegative => x >= 0.0,
                Check::PositiveInteger => x >= 1.0 && x.fract() == 0.0 && x <= 1e6,
                Check::Range(a, b) => x >= a && x <= b,
                Check::Open(a, b) => x > a && x < b,
            }
    }
    pub(super) fn describe(self) -> String {
        match self {
            Check::Positive => "a positive finite number".into(),
            Check::NonNegative => "a finite number >= 0".into(),
            Check::PositiveInteger => "a positive whole number".into(),
            Check::Range(a, b) => format!("a number in [{a}, {b}]"),
            Check::Open(a, b) => format!("a number strictly between {a} and {b}"),
        }
    }
}

/// One physical scalar of `[gear]` or `[lubricant]`; also usable as an axis.
pub struct ParamSpec {
    pub table: &'static str,
    pub key: &'static str,
    pub unit: &'static str,
    pub check: Check,
    pub help: &'static str,
    pub field: fn(&mut Physical) -> &mut f64,
}

/// `table key "unit" check "help";` per scalar: the `Physical` field of
/// the key's name.
macro_rules! params {
    ($($table:ident $key:ident $unit:literal $check:expr, $help:literal;)*) => {
        &[$(ParamSpec {
            table: stringify!($table),
            key: stringify!($key),
            unit: $unit,
            check: $check,
            help: $help,
            field: |p: &mut Physical| &mut p.$key,
        }),*]
    };
}

use Check::*;

/// Every scalar parameter, in CSV-column order of preference.
#[rustfmt::skip]
pub static PARAMS: &[ParamSpec] = params![
    lubricant viscosity "Pa s" Positive, "lubricant viscosity η";
    lubricant film_width "m" Positive, "film width 2a";
    lubricant roughness "m" Positive, "composite roughness h_min (film saturation)";
    gear teeth_pinion "" PositiveInteger, "pinion teeth z_p";
    gear teeth_gear "" PositiveInteger, "gear teeth z_g";
    gear module "m" Positive, "module m";
    gear pressure_angle_deg "deg" Open(0.0, 90.0), "pressure angle φ";
    gear face_width "m" Positive, "face width w";
    gear base_radius_pinion "m" Positive, "base radius r_p";
    gear base_radius_gear "m" Positive, "base radius r_g";
    gear inertia_pinion "kg m^2" Positive, "moment of inertia I_p";
    gear inertia_gear "kg m^2" Positive, "moment of inertia I_g";
    gear backlash "m" Positive, "total backlash 2b";
    gear mesh_stiffness "N/m" Positive, "mean mesh stiffness k_m";
    gear contact_ratio "" Range(1.0, 2.0), "contact ratio ε";
    gear damping_ratio "" NonNegative, "mesh damping ratio ζ";
    gear torque "N m" NonNegative, "input torque T_d";
    gear friction "" NonNegative, "Coulomb friction coefficient μ";
];

pub fn param_spec(key: &str) -> Option<&'static ParamSpec> {
    PARAMS.iter().find(|s| s.key == key)
}
