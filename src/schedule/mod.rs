//! Which operating points run, in what order, from which state: grids of
//! independent points and speed sweeps with continuation, both as lanes.

pub mod starts;
pub mod substeps;

use crate::config::{
    Axis, AxisKey, AxisValues, Config, ConfigError, Direction, PARAMS, param_spec,
    validate_instance,
};
use crate::model::{Options, Physical};

/// One instance walking its speeds in order, carrying its state (a grid point
/// is a lane of one speed).
#[derive(Clone, Debug, Default)]
pub struct Lane {
    pub phys: Physical,
    pub opt: Options,
    pub speeds: Vec<f64>,
    pub direction: Option<Direction>,
    /// the operating point (grid) or lane pair (sweep: both directions
    /// share it) this lane belongs to: its index in the product of the axes
    pub point: usize,
    /// its index on each axis of the product, in the axes' order (a sweep's
    /// speed axis left out)
    pub coords: Vec<u32>,
    /// which of the point's `[starts]` it runs from (0: static equilibrium)
    pub start: u32,
    pub init: starts::Initial,
}

/// One combination of the axes: the instance's parameters, its speed when
/// the axes have one, and its index on each axis.
type Combination = (Physical, Options, Option<f64>, Vec<u32>);

/// Every combination of the axes (Cartesian product, first axis slowest).
fn product(cfg: &Config, axes: &[&Axis], table: &str) -> Result<Vec<Combination>, ConfigError> {
    let mut out = vec![(cfg.phys.clone(), cfg.opt, None, vec![])];
    for axis in axes {
        let mut next = Vec::with_capacity(out.len() * axis.values.len());
        for (phys, opt, rpm, coords) in &out {
            for j in 0..axis.values.len() {
                let (mut p, mut o, mut r) = (phys.clone(), *opt, *rpm);
                match (&axis.key, &axis.values) {
                    (AxisKey::Speed, AxisValues::Numbers(v)) => r = Some(v[j]),
                    (AxisKey::Model, AxisValues::Models(m)) => o.model = m[j],
                    (AxisKey::Param(k), AxisValues::Numbers(v)) => {
                        *(param_spec(k).expect("known key").field)(&mut p) = v[j]
                    }
                    _ => unreachable!("axis values match their key"),
                }
                let mut c = coords.clone();
                c.push(j as u32);
                next.push((p, o, r, c));
            }
        }
        out = next;
        if out.len() > 50_000_000 {
            return Err(ConfigError {
                file: cfg.file.display().to_string(),
                key: format!("[{table}]"),
                message: "more than 50 million combinations; split the run with --shard".into(),
            });
        }
    }
    Ok(out)
}

/// The lanes of `[grid]`: one per combination of its axes.
pub fn grid_lanes(cfg: &Config) -> Result<Vec<Lane>, ConfigError> {
    let axes = cfg.grid.as_ref().ok_or_else(|| ConfigError {
        file: cfg.file.display().to_string(),
        key: "[grid]".into(),
        message: "missing: the grid command needs a [grid] table with at least speed_rpm".into(),
    })?;
    let refs: Vec<&Axis> = axes.iter().collect();
    let combos = product(cfg, &refs, "grid")?;
    let k = cfg.starts.count as usize;
    if combos.len().saturating_mul(k) > 50_000_000 {
        return Err(ConfigError {
            file: cfg.file.display().to_string(),
            key: "[starts] count".into(),
            message: format!(
                "{} points x {k} starts is more than 50 million instances; split the run with --shard",
                combos.len()
            ),
        });
    }
    let mut lanes = Vec::with_capacity(combos.len() * k);
    for (point, (phys, opt, rpm, coords)) in combos.into_iter().enumerate() {
        let rpm = rpm.expect("grid has a speed axis");
        validate_instance(cfg, &phys, Some(rpm))?;
        for (start, init) in starts::initials(&cfg.starts, &phys).into_iter().enumerate() {
            lanes.push(Lane {
                phys: phys.clone(),
                opt,
                speeds: vec![rpm],
                direction: None,
                point,
                coords: coords.clone(),
                start: start as u32,
                init,
            });
        }
    }
    Ok(lanes)
}

/// The lanes of `[sweep]`: one per combination of its non-speed axes and
/// direction; the up lane walks the speeds upwards, the down lane downwards.
pub fn sweep_lanes(cfg: &Config) -> Result<Vec<Lane>, ConfigError> {
    let sw = cfg.sweep.as_ref().ok_or_else(|| ConfigError {
        file: cfg.file.display().to_string(),
        key: "[sweep]".into(),
        message:
            "missing: the sweep command needs a [sweep] table with speed_rpm = { from, to, ratio }"
                .into(),
    })?;
    let refs: Vec<&Axis> = sw.axes.iter().collect();
    let mut lanes = vec![];
    for (point, (phys, opt, _, coords)) in product(cfg, &refs, "sweep")?.into_iter().enumerate() {
        for &rpm in &sw.speeds {
            validate_instance(cfg, &phys, Some(rpm))?;
        }
        for &d in &sw.directions {
            let mut speeds = sw.speeds.clone();
            if d == Direction::Down {
                speeds.reverse();
            }
            lanes.push(Lane {
                phys: phys.clone(),
                opt,
                speeds,
                direction: Some(d),
                point,
                coords: coords.clone(),
                ..Lane::default()
            });
        }
    }
    Ok(lanes)
}

/// The families of `[branches]`: one lane per combination of its
/// non-speed axes (its speeds left empty: a branch sets its own).
pub fn branch_families(cfg: &Config) -> Result<Vec<Lane>, ConfigError> {
    let br = cfg.branches.as_ref().ok_or_else(|| ConfigError {
        file: cfg.file.display().to_string(),
        key: "[branches]".into(),
        message:
            "missing: the branches command needs a [branches] table with speed_rpm = { from, to }"
                .into(),
    })?;
    let refs: Vec<&Axis> = br.axes.iter().collect();
    let mut lanes = vec![];
    for (point, (phys, opt, _, coords)) in product(cfg, &refs, "branches")?.into_iter().enumerate()
    {
        validate_instance(cfg, &phys, Some(br.from))?;
        validate_instance(cfg, &phys, Some(br.to))?;
        lanes.push(Lane {
            phys,
            opt,
            point,
            coords,
            ..Lane::default()
        });
    }
    Ok(lanes)
}

/// Swept scalar parameters beyond viscosity and film width, in PARAMS order:
/// the extra CSV columns.
pub fn extra_columns(axes: &[Axis]) -> Vec<&'static str> {
    PARAMS
        .iter()
        .map(|s| s.key)
        .filter(|k| *k != "viscosity" && *k != "film_width")
        .filter(|k| axes.iter().any(|a| a.key == AxisKey::Param(k)))
        .collect()
}
