//! `[starts]` (grid only): the initial states of every operating point.

use super::{Config, ConfigError, Key, read::*};
use toml::Value;

/// `[starts]` (grid only): how many initial states each operating point
/// runs from, and the box the others fill (start 0 is static equilibrium).
/// A range left out is the gear's default (`schedule::starts`).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Starts {
    pub count: u32,
    /// added to the static DTE (m)
    pub dte_range: Option<[f64; 2]>,
    /// m/s
    pub rate_range: Option<[f64; 2]>,
    /// mesh phase in cycles, [0, 1]
    pub phase_range: [f64; 2],
    pub seed: u64,
}

impl Default for Starts {
    fn default() -> Self {
        Starts {
            count: 1,
            dte_range: None,
            rate_range: None,
            phase_range: [0.0, 0.0],
            seed: 0,
        }
    }
}

/// Most starts per operating point.
pub const MAX_STARTS: u32 = 1 << 20;

/// `[lo, hi]`, finite, and within `bound` (what the message says of it)
/// when `bound` holds it.
fn range(
    at: &At,
    v: &Value,
    bound: fn([f64; 2]) -> bool,
    what: &str,
) -> Result<[f64; 2], ConfigError> {
    let a = v.as_array().filter(|a| a.len() == 2);
    let a = a.ok_or_else(|| at.err(format!("expected [lo, hi], found {}", type_name(v))))?;
    let (lo, hi) = (number(at, &a[0])?, number(at, &a[1])?);
    if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
        return Err(at.err(format!("[{lo}, {hi}] is not allowed: finite, lo <= hi")));
    }
    if !bound([lo, hi]) {
        return Err(at.err(format!("[{lo}, {hi}] is not allowed: {what}")));
    }
    Ok([lo, hi])
}

pub(super) static KEYS: &[Key<Config>] = keys![Config;
    count: |at, v, cfg| {
        let n = integer(at, v, 1)?;
        if n > MAX_STARTS {
            return Err(at.err(format!("{n} is not allowed: 1..={MAX_STARTS} starts per operating point")));
        }
        cfg.starts.count = n
    };
    dte_range: |at, v, cfg| {
        let what = "a deviation from the static DTE in metres, within ±0.1 m";
        cfg.starts.dte_range = Some(range(at, v, |r| r[0].abs().max(r[1].abs()) <= 0.1, what)?)
    };
    rate_range: |at, v, cfg| {
        let what = "a DTE rate in m/s, within ±1000";
        cfg.starts.rate_range = Some(range(at, v, |r| r[0].abs().max(r[1].abs()) <= 1e3, what)?)
    };
    phase_range: |at, v, cfg| {
        let what = "mesh phases in cycles, within [0, 1]";
        cfg.starts.phase_range = range(at, v, |r| !(r[0] < 0.0 || r[1] > 1.0), what)?
    };
    seed: |at, v, cfg| {
        cfg.starts.seed = match v {
            Value::Integer(i) if *i >= 0 => *i as u64,
            _ => return Err(at.err(format!("expected a whole number >= 0, found {v}"))),
        }
    };
];
