//! `[sweep]`: speeds swept up and down a geometric axis, each from the end
//! state of the one before, over every combination of the other axes.

use super::grid::{Axis, numeric_axis, parse_axes};
use super::{ConfigError, Key, names, read::*, read_in_order};
use toml::Value;

#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Direction {
    Up,
    Down,
}

#[derive(Clone, Debug)]
pub struct SweepSpec {
    /// ascending speeds, geometric
    pub speeds: Vec<f64>,
    pub directions: Vec<Direction>,
    pub overlap_tolerance: f64,
    /// the non-speed axes
    pub axes: Vec<Axis>,
}

pub(super) static KEYS: &[Key<SweepSpec>] = keys![SweepSpec;
    directions: |at, v, s| {
        let a = v.as_array().filter(|a| !a.is_empty());
        let a = a.ok_or_else(|| at.err("expected a non-empty list of \"up\" and/or \"down\""))?;
        let words = [("up", Direction::Up), ("down", Direction::Down)];
        s.directions = a.iter().map(|d| pick(at, d, &words)).collect::<Result<_, _>>()?;
        s.directions.dedup()
    };
    overlap_tolerance: |at, v, s| {
        let x = number(at, v)?;
        if !(x.is_finite() && x > 0.0) {
            return Err(at.err(format!("{x} is not allowed: a positive relative difference, e.g. 0.1")));
        }
        s.overlap_tolerance = x
    };
];

/// The speeds first (required), then the table's keys, then its axes.
pub(super) fn read(at: &At, v: &Value) -> Result<SweepSpec, ConfigError> {
    let t = table(at, v)?;
    let at = at.inside().key("speed_rpm");
    let sv = t.get("speed_rpm");
    let sv = sv.ok_or_else(|| at.err("missing: a sweep needs speed_rpm = { from, to, ratio }"))?;
    if !matches!(sv, Value::Table(st) if st.contains_key("ratio")) {
        return Err(at.err(
            "a sweep's speeds must be geometric: speed_rpm = { from, to, ratio } with ratio > 1",
        ));
    }
    let mut sweep = SweepSpec {
        speeds: numeric_axis(&at, sv)?,
        directions: vec![Direction::Up, Direction::Down],
        overlap_tolerance: 0.1,
        axes: vec![],
    };
    read_in_order(&at, KEYS, t, &mut sweep)?;
    sweep.axes = parse_axes(&at, t, &[&["speed_rpm"], &names(KEYS)[..]].concat())?;
    Ok(sweep)
}
