//! `[diagnostics]`: what a run observes beyond the moments.

use super::{Config, ConfigError, Key, read::*, walk};
use crate::observe::{lyapunov, orders, plugins, poincare};
use crate::stepping::Stepping;
use toml::Value;

pub(super) static KEYS: &[Key<Config>] = keys![Config;
    poincare_points: |at, v, cfg| {
        let (n, max) = (integer(at, v, 0)?, poincare::MAX_POINTS);
        if n == 1 || n > max {
            return Err(at.err(format!("{n} is not allowed: 0 (no section) or 2..={max} section points per operating point")));
        }
        cfg.sim.diag.poincare_points = n
    };
    harmonics: |at, v, cfg| {
        let a = v.as_array().ok_or_else(|| at.err(format!("expected a list of mesh orders, e.g. [0.5, 1, 2, 3], found {}", type_name(v))))?;
        let mut hs = vec![];
        for x in a {
            let h = number(at, x)?;
            let m = 4.0 * h;
            if !(h > 0.0 && h <= 8.0 && m == m.round()) {
                return Err(at.err(format!("{h} is not allowed: a mesh order k with 0 < k <= 8 and 4k a whole number (0.25, 0.5, 1, 1.5, ...)")));
            }
            if hs.contains(&h) {
                return Err(at.err(format!("{h} is listed twice")));
            }
            hs.push(h);
        }
        if hs.len() > orders::MAX_ORDERS {
            return Err(at.err(format!("{} orders are not allowed: at most {}", hs.len(), orders::MAX_ORDERS)));
        }
        cfg.sim.diag.harmonics = hs
    };
    lyapunov: |at, v, cfg| cfg.sim.diag.lyapunov = boolean(at, v)?;
    lyapunov_offset: |at, v, cfg| {
        let x = number(at, v)?;
        // the kernel reads it as an f32: a normal one, and far below any
        // attractor's size
        if !(1e-30..=1e-5).contains(&x) {
            return Err(at.err(format!("{x} is not allowed: an offset d0 in DTE (m) with 1e-30 <= d0 <= 1e-5 (defaults: {:e} in f32, {:e} in f32 with contact events located, {:e} in f64)", lyapunov::OFFSET_F32, lyapunov::OFFSET_F32_LOCATED, lyapunov::OFFSET_F64)));
        }
        cfg.sim.diag.lyapunov_offset = Some(x)
    };
    observers: |at, v, cfg| {
        let known = plugins::names();
        let a = v.as_array().ok_or_else(|| at.err(format!("expected a list of observer names ({}), found {}", known.join(", "), type_name(v))))?;
        let mut on: Vec<String> = vec![];
        for x in a {
            let name = x.as_str().ok_or_else(|| at.err(format!("expected an observer's name, found {}", type_name(x))))?;
            if !known.contains(&name) {
                let hint = did_you_mean(name, &known).map(|s| format!(" (did you mean \"{s}\"?)"));
                return Err(at.err(format!("\"{name}\" is not an observer{}: these are {}", hint.unwrap_or_default(), known.join(", "))));
            }
            if on.iter().any(|o| o == name) {
                return Err(at.err(format!("\"{name}\" is listed twice")));
            }
            on.push(name.to_string());
        }
        cfg.sim.diag.observers = on
    };
    orbits: |at, v, cfg| cfg.sim.diag.orbits = boolean(at, v)?;
];

/// The table, then what orbits need of the rest of the run.
pub(super) fn read(at: &At, v: &Value, cfg: &mut Config) -> Result<(), ConfigError> {
    walk(at, v, cfg)?;
    let at = at.inside().key("orbits");
    if cfg.sim.diag.orbits && cfg.sim.stepping != Stepping::MeshLocked {
        return Err(at.err("needs [simulation] stepping = \"mesh-locked\": an orbit is a fixed point of the map at mesh phase 0, which is a step boundary only when the steps are locked to the mesh cycle (sample-locked steps cross it anywhere in a step)"));
    }
    if cfg.sim.diag.orbits && cfg.sim.diag.poincare_points == 0 {
        return Err(at.err("needs the section (poincare_points >= 2): the orbits are seeded by the period it finds"));
    }
    Ok(())
}
