//! The axes, and `[grid]`: a table of nothing but axes, a speed among them.

use super::{ConfigError, PARAMS, param_spec, read::*};
use crate::model::Model;
use toml::{Table, Value};

/// What an axis sweeps.
#[derive(Clone, Debug, PartialEq)]
pub enum AxisKey {
    Speed,
    Model,
    Param(&'static str),
}

impl AxisKey {
    pub fn name(&self) -> &str {
        match self {
            AxisKey::Speed => "speed_rpm",
            AxisKey::Model => "model",
            AxisKey::Param(k) => k,
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub enum AxisValues {
    Numbers(Vec<f64>),
    Models(Vec<Model>),
}

impl AxisValues {
    pub fn len(&self) -> usize {
        match self {
            AxisValues::Numbers(v) => v.len(),
            AxisValues::Models(v) => v.len(),
        }
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct Axis {
    pub key: AxisKey,
    pub values: AxisValues,
}

/// An axis: a list, `{ from, to, count }` (linear) or `{ from, to, ratio }`
/// (geometric, from·q^j while <= to).
pub(super) fn numeric_axis(at: &At, v: &Value) -> Result<Vec<f64>, ConfigError> {
    let key = at.key;
    let vals = match v {
        Value::Array(a) => {
            if a.is_empty() {
                return Err(at.err("the axis is empty: give at least one value"));
            }
            a.iter()
                .map(|x| number(at, x))
                .collect::<Result<Vec<_>, _>>()?
        }
        Value::Float(_) | Value::Integer(_) => vec![number(at, v)?],
        Value::Table(t) => {
            let allowed = ["from", "to", "count", "ratio"];
            for k in t.keys() {
                if !allowed.contains(&k.as_str()) {
                    return Err(at.key(&format!("{key}.{k}")).err(format!("unknown key;{} an axis table has from, to and count (linear) or ratio (geometric)", did_you_mean(k, &allowed).map(|s| format!(" did you mean {s}?")).unwrap_or_default())));
                }
            }
            let get = |k: &str| -> Result<f64, ConfigError> {
                let x = t.get(k).ok_or_else(|| {
                    at.err(format!(
                        "missing `{k}`: an axis table needs from, to and count or ratio"
                    ))
                })?;
                let sub = format!("{key}.{k}");
                let x = number(&at.key(&sub), x)?;
                if !x.is_finite() {
                    return Err(at.key(&sub).err("must be finite"));
                }
                Ok(x)
            };
            let from = get("from")?;
            let to = get("to")?;
            if to < from {
                return Err(at.err(format!("reversed axis: from = {from} > to = {to}; give from <= to (direction is set elsewhere)")));
            }
            match (t.get("count"), t.get("ratio")) {
                (Some(n), None) => {
                    let count = format!("{key}.count");
                    let n = integer(&at.key(&count), n, 1)?;
                    if n > 1_000_000 {
                        return Err(at.key(&count).err("at most 1,000,000 values per axis"));
                    }
                    if n == 1 {
                        vec![from]
                    } else {
                        (0..n)
                            .map(|j| from + (to - from) * j as f64 / (n - 1) as f64)
                            .collect()
                    }
                }
                (None, Some(_)) => {
                    let q = get("ratio")?;
                    let ratio = format!("{key}.ratio");
                    if q <= 1.0 {
                        return Err(at.key(&ratio).err(format!(
                            "{q} is not allowed: a geometric axis needs ratio > 1"
                        )));
                    }
                    if from <= 0.0 {
                        let from = format!("{key}.from");
                        return Err(at.key(&from).err("a geometric axis needs from > 0"));
                    }
                    let mut out = vec![];
                    let mut j = 0;
                    loop {
                        let x = from * q.powi(j);
                        if x > to * (1.0 + 1e-12) {
                            break;
                        }
                        if out.len() >= 1_000_000 {
                            return Err(at.key(&ratio).err("this ratio gives more than 1,000,000 values; use a larger ratio or a narrower range"));
                        }
                        out.push(x);
                        j += 1;
                    }
                    out
                }
                _ => {
                    return Err(
                        at.err("give exactly one of `count` (linear) or `ratio` (geometric)")
                    );
                }
            }
        }
        _ => {
            return Err(at.err(format!(
                "expected a list, a number or {{ from, to, count|ratio }}, found {}",
                type_name(v)
            )));
        }
    };
    for x in &vals {
        if !x.is_finite() {
            return Err(at.err(format!("{x} is not allowed: axis values must be finite")));
        }
    }
    Ok(vals)
}

/// The axes of an axis table: every key but the table's own (`skip`).
pub(super) fn parse_axes(at: &At, t: &Table, skip: &[&str]) -> Result<Vec<Axis>, ConfigError> {
    let mut axes = vec![];
    for (k, v) in t {
        let at = at.key(k);
        if skip.contains(&k.as_str()) {
            continue;
        }
        if k == "speed_rpm" {
            let vals = numeric_axis(&at, v)?;
            for &x in &vals {
                if !(x > 0.0) {
                    return Err(
                        at.err(format!("{x} is not allowed: speeds must be positive (rpm)"))
                    );
                }
            }
            axes.push(Axis {
                key: AxisKey::Speed,
                values: AxisValues::Numbers(vals),
            });
        } else if k == "model" {
            let list = match v {
                Value::Array(a) if !a.is_empty() => a
                    .iter()
                    .map(|m| model(&at, m))
                    .collect::<Result<Vec<_>, _>>()?,
                Value::Array(_) => {
                    return Err(at.err("the axis is empty: give at least one model"));
                }
                other => vec![model(&at, other)?],
            };
            axes.push(Axis {
                key: AxisKey::Model,
                values: AxisValues::Models(list),
            });
        } else if let Some(spec) = param_spec(k) {
            let vals = numeric_axis(&at, v)?;
            for x in &vals {
                checked(&at, spec, &Value::Float(*x))?;
            }
            axes.push(Axis {
                key: AxisKey::Param(spec.key),
                values: AxisValues::Numbers(vals),
            });
        } else {
            let mut allowed: Vec<&str> = vec!["speed_rpm", "model"];
            allowed.extend(skip.iter().copied());
            allowed.extend(PARAMS.iter().map(|s| s.key));
            return Err(unknown(&at, &allowed));
        }
    }
    // speed first, then file order (toml tables iterate sorted; order for the
    // CSV is fixed by the writer anyway)
    axes.sort_by_key(|a| !matches!(a.key, AxisKey::Speed));
    Ok(axes)
}

/// `[grid]`: its axes, one of them the speed.
pub(super) fn read(at: &At, v: &Value) -> Result<Vec<Axis>, ConfigError> {
    let axes = parse_axes(&at.inside(), table(at, v)?, &[])?;
    if !axes.iter().any(|a| a.key == AxisKey::Speed) {
        return Err(at
            .inside()
            .key("speed_rpm")
            .err("missing: a grid needs a speed axis, e.g. speed_rpm = [1217.0, 3011.0]"));
    }
    Ok(axes)
}
