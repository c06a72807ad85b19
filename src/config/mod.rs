//! TOML config -> typed, validated run description.
//!
//! Parsed by hand from a `toml::Table` rather than by serde derive so that
//! every error can name the file, the table and key, the offending value and
//! what is allowed, in one line (serde's messages name neither the table nor
//! the allowed range).
//!
//! One schema: each table is its list of keys (`Key`: a name and what its
//! value sets), beside the physical scalars of `PARAMS` (and, in `[grid]`,
//! `[sweep]` and `[branches]`, the axes). The lists drive the parsing and
//! the messages alike: a key is known exactly when a list holds it, and an
//! unknown one is told the list.

use crate::model::{Options, Physical};
use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::LazyLock;
use toml::{Table, Value};

/// `name: |at, value, out| statement;` per key: a `&[Key<T>]`.
macro_rules! keys {
    ($t:ty; $($name:ident: |$at:ident, $v:ident, $out:ident| $set:expr;)*) => {
        &[$($crate::config::Key::<$t> {
            name: stringify!($name),
            set: |$at, $v, $out| {
                $set;
                Ok(())
            },
        }),*]
    };
}

mod branches;
mod diagnostics;
mod gear;
mod grid;
mod lubricant;
mod params;
mod read;
mod simulation;
mod starts;
mod sweep;
#[cfg(test)]
mod tests;

pub use branches::BranchesSpec;
pub use grid::{Axis, AxisKey, AxisValues};
pub use params::{Check, PARAMS, ParamSpec, param_spec};
use read::*;
pub use simulation::{Precision, Simulation, Substeps};
pub use starts::{MAX_STARTS, Starts};
pub use sweep::{Direction, SweepSpec};

/// An invalid config: the CLI prints it as one line and exits with status 2.
#[derive(Debug, Clone, PartialEq)]
pub struct ConfigError {
    pub file: String,
    /// `[table] key`, or empty for file-level problems
    pub key: String,
    pub message: String,
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.key.is_empty() {
            write!(f, "{}: {}", self.file, self.message)
        } else {
            write!(f, "{}: {}: {}", self.file, self.key, self.message)
        }
    }
}

impl std::error::Error for ConfigError {}

#[derive(Clone, Debug)]
pub struct Config {
    pub file: PathBuf,
    pub phys: Physical,
    pub opt: Options,
    pub sim: Simulation,
    /// `[grid]` axes in file order, speed first
    pub grid: Option<Vec<Axis>>,
    pub sweep: Option<SweepSpec>,
    pub branches: Option<BranchesSpec>,
    /// `[starts]`: the initial states of every grid point
    pub starts: Starts,
    /// the file as parsed, for the manifest
    pub raw: Table,
}

/// A key of a table: its name, and what its value sets in `T` (the config,
/// or the part of it the table builds), or why the value is not allowed.
pub struct Key<T> {
    pub name: &'static str,
    set: fn(&At, &Value, &mut T) -> Result<(), ConfigError>,
}

fn names<T>(keys: &[Key<T>]) -> Vec<&'static str> {
    keys.iter().map(|k| k.name).collect()
}

/// The top level, in the order the messages list it: the model, then each
/// table as its own list reads it.
static TOP: &[Key<Config>] = keys![Config;
    model: |at, v, cfg| cfg.opt.model = model(at, v)?;
    gear: |at, v, cfg| walk(at, v, cfg)?;
    lubricant: |at, v, cfg| walk(at, v, cfg)?;
    simulation: |at, v, cfg| walk(at, v, cfg)?;
    diagnostics: |at, v, cfg| diagnostics::read(at, v, cfg)?;
    grid: |at, v, cfg| cfg.grid = Some(grid::read(at, v)?);
    sweep: |at, v, cfg| cfg.sweep = Some(sweep::read(at, v)?);
    branches: |at, v, cfg| cfg.branches = Some(branches::read(at, v)?);
    starts: |at, v, cfg| walk(at, v, cfg)?;
];

/// The keys of a table read key by key (`walk`), "" the top level.
fn flat(table: &str) -> &'static [Key<Config>] {
    match table {
        "" => TOP,
        "gear" => gear::KEYS,
        "lubricant" => lubricant::KEYS,
        "simulation" => simulation::KEYS,
        "diagnostics" => diagnostics::KEYS,
        "starts" => starts::KEYS,
        _ => &[],
    }
}

/// The keys of a table beyond its physical scalars (and beyond the axes of
/// `[grid]`, `[sweep]` and `[branches]`).
fn own_keys(table: &str) -> Vec<&'static str> {
    match table {
        "sweep" => names(sweep::KEYS),
        "branches" => names(branches::KEYS),
        t => names(flat(t)),
    }
}

/// Every key of the schema outside `PARAMS` (which carry their own table)
/// and the axes: (table, key), "" the top level. tests/config_reference.rs
/// keeps the README's config reference equal to this list and `PARAMS`.
pub static KEYS: LazyLock<Vec<(&str, &str)>> = LazyLock::new(|| {
    let tables = std::iter::once("").chain(names(TOP));
    tables
        .flat_map(|t| own_keys(t).into_iter().map(move |k| (t, k)))
        .collect()
});

/// The keys of one table: its physical scalars, then the rest, in the
/// lists' order.
pub fn keys_of(table: &str) -> Vec<&'static str> {
    PARAMS
        .iter()
        .filter(|s| s.table == table)
        .map(|s| s.key)
        .chain(own_keys(table))
        .collect()
}

/// The table the top-level key `at` names, read key by key in the file's
/// order: each a physical scalar of the table or one of its own keys.
fn walk(at: &At, v: &Value, cfg: &mut Config) -> Result<(), ConfigError> {
    for (k, v) in table(at, v)? {
        let at = at.inside().key(k);
        if let Some(spec) = param_spec(k).filter(|s| s.table == at.table) {
            *(spec.field)(&mut cfg.phys) = checked(&at, spec, v)?;
        } else if let Some(key) = flat(at.table).iter().find(|key| key.name == k) {
            (key.set)(&at, v, cfg)?;
        } else {
            return Err(unknown(&at, &keys_of(at.table)));
        }
    }
    Ok(())
}

/// Those of `keys` that the table `t` holds, in the list's order.
fn read_in_order<T>(at: &At, keys: &[Key<T>], t: &Table, out: &mut T) -> Result<(), ConfigError> {
    for key in keys {
        if let Some(v) = t.get(key.name) {
            (key.set)(&at.key(key.name), v, out)?;
        }
    }
    Ok(())
}

fn syntax(text: &str, file: &str) -> Result<Table, ConfigError> {
    text.parse::<Table>().map_err(|e| {
        let (line, col) = e
            .span()
            .map(|s| {
                let before = &text[..s.start.min(text.len())];
                (
                    before.matches('\n').count() + 1,
                    before.len() - before.rfind('\n').map(|i| i + 1).unwrap_or(0) + 1,
                )
            })
            .unwrap_or((0, 0));
        ConfigError {
            file: file.to_string(),
            key: String::new(),
            message: format!(
                "TOML syntax error at line {line}, column {col}: {}",
                e.message().trim()
            ),
        }
    })
}

pub fn parse_str(text: &str, file: &str) -> Result<Config, ConfigError> {
    let root = syntax(text, file)?;
    let top = At {
        file,
        table: "",
        key: "",
    };
    if let Some(k) = root.keys().find(|k| !TOP.iter().any(|t| t.name == *k)) {
        return Err(unknown(&top.key(k), &keys_of("")));
    }
    let mut cfg = Config {
        file: PathBuf::from(file),
        phys: Physical::default(),
        opt: Options::default(),
        sim: Simulation::default(),
        grid: None,
        sweep: None,
        branches: None,
        starts: Starts::default(),
        raw: Table::new(),
    };
    // the run's own tables, then the axis tables
    for axes in [false, true] {
        let late = |k: &&Key<Config>| matches!(k.name, "grid" | "sweep" | "branches") == axes;
        for key in TOP.iter().filter(late) {
            if let Some(v) = root.get(key.name) {
                (key.set)(&top.key(key.name), v, &mut cfg)?;
            }
        }
        if !axes && cfg.sim.samples_per_point() > u32::MAX as u64 {
            let at = top.key("simulation").inside().key("discard");
            return Err(at.err("discard + average must fit in 32 bits"));
        }
    }
    cfg.raw = root;
    validate_instance(&cfg, &cfg.phys, None)?;
    Ok(cfg)
}

pub fn load(path: &Path) -> Result<Config, ConfigError> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| ConfigError {
        file: file.clone(),
        key: String::new(),
        message: format!("cannot read the config: {e}"),
    })?;
    parse_str(&text, &file)
}

/// Checks that involve several keys, for one combination of axis values.
/// `rpm` when the speed is known.
pub fn validate_instance(cfg: &Config, p: &Physical, rpm: Option<f64>) -> Result<(), ConfigError> {
    let file = cfg.file.to_string_lossy();
    let at = |table, key| At {
        file: &file,
        table,
        key,
    };
    if p.roughness >= 0.5 * p.backlash {
        return Err(at("lubricant", "roughness").err(format!("{} is not allowed: the film saturates below h_min, which must be less than backlash / 2 = {}", p.roughness, 0.5 * p.backlash)));
    }
    let d = p.derived();
    if let Some(sp) = p.pitch_point
        && !(sp < p.contact_ratio * d.base_pitch)
    {
        return Err(at("gear", "pitch_point").err(format!("{sp} is not allowed: the pitch point must lie on the path of contact, below contact_ratio * base pitch = {}", p.contact_ratio * d.base_pitch)));
    }
    // radii of curvature stay positive over the whole path (with margin for the
    // overshoot of the fourier30 series)
    let (r0p, r0g) = p.rho0();
    let (lo, hi) = (-0.1 * d.base_pitch, (p.contact_ratio + 0.1) * d.base_pitch);
    if r0p + lo <= 0.0 || r0g - hi <= 0.0 {
        return Err(at("gear", "base_radius_pinion").err(format!("the geometry puts the path of contact outside the base circles (radius of curvature <= 0 within the path): check base radii ({}, {}), pressure angle {} deg, module {} and pitch_point", p.base_radius_pinion, p.base_radius_gear, p.pressure_angle_deg, p.module)));
    }
    if let Some(rpm) = rpm {
        let fm_dt = p.teeth_pinion * rpm / 60.0 * cfg.sim.dt;
        if fm_dt > 0.5 {
            return Err(at("grid", "speed_rpm").err(format!("{rpm} rpm is not allowed with dt = {}: fewer than two samples per mesh cycle (f_m·dt = {fm_dt:.3} > 0.5)", cfg.sim.dt)));
        }
    }
    Ok(())
}
