//! `[branches]`: the speed range each family's branches are followed over.

use super::grid::{Axis, parse_axes};
use super::{ConfigError, Key, names, read::*, read_in_order};
use toml::Value;

/// `[branches]`: the speed range each family's branches are followed over,
/// how deep period doublings are followed, the arclength steps (as speed
/// steps: z's speed unit is 100 rpm), and the non-speed axes: every
/// combination one family.
#[derive(Clone, Debug)]
pub struct BranchesSpec {
    pub from: f64,
    pub to: f64,
    pub max_period: u32,
    /// the smallest and largest arclength step, in rpm of speed
    pub step_rpm: [f64; 2],
    /// the stable points' metrics over the averaging window from the fixed
    /// point (`metrics = "window"`, MODEL.md §12), or the orbit's own over
    /// four periods (`"orbit"`, as the unstable points' are)
    pub window_metrics: bool,
    pub axes: Vec<Axis>,
}

/// `{ a, b }` in rpm, exactly those two keys: their numbers, or `msg`.
fn pair(at: &At, v: &Value, [a, b]: [&str; 2], msg: &str) -> Result<[f64; 2], ConfigError> {
    let st = v
        .as_table()
        .filter(|st| st.len() == 2 && st.contains_key(a) && st.contains_key(b));
    let st = st.ok_or_else(|| at.err(msg))?;
    Ok([number(at, &st[a])?, number(at, &st[b])?])
}

pub(super) static KEYS: &[Key<BranchesSpec>] = keys![BranchesSpec;
    max_period: |at, v, b| {
        let x = number(at, v)?;
        if !((1.0..=64.0).contains(&x) && x.fract() == 0.0) {
            return Err(at.err(format!("{x} is not allowed: a whole number of mesh cycles, 1 to 64")));
        }
        b.max_period = x as u32
    };
    step_rpm: |at, v, b| {
        let msg = "expected { min, max } in rpm, 0 < min <= max";
        let [lo, hi] = pair(at, v, ["min", "max"], msg)?;
        if !(lo > 0.0 && hi >= lo && hi.is_finite()) {
            return Err(at.err(format!("{{ min = {lo}, max = {hi} }}: {msg}")));
        }
        b.step_rpm = [lo, hi]
    };
    metrics: |at, v, b| b.window_metrics = pick(at, v, &[("window", true), ("orbit", false)])?;
];

/// The speed range first (required), then the table's keys, then its axes.
pub(super) fn read(at: &At, v: &Value) -> Result<BranchesSpec, ConfigError> {
    let t = table(at, v)?;
    let at = at.inside().key("speed_rpm");
    let msg = "expected { from, to } in rpm, 0 < from < to";
    let sv = t.get("speed_rpm");
    let sv = sv.ok_or_else(|| at.err("missing: branches need speed_rpm = { from, to }"))?;
    let [from, to] = pair(&at, sv, ["from", "to"], msg)?;
    if !(from > 0.0 && to > from && to.is_finite()) {
        return Err(at.err(format!("{{ from = {from}, to = {to} }}: {msg}")));
    }
    let mut branches = BranchesSpec {
        from,
        to,
        max_period: 4,
        step_rpm: [0.01, 20.0],
        window_metrics: true,
        axes: vec![],
    };
    read_in_order(&at, KEYS, t, &mut branches)?;
    branches.axes = parse_axes(&at, t, &[&["speed_rpm"], &names(KEYS)[..]].concat())?;
    Ok(branches)
}
