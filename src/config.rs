//! TOML config -> typed, validated run description.
//!
//! Parsed by hand from a `toml::Table` rather than by serde derive so that
//! every error can name the file, the table and key, the offending value and
//! what is allowed, in one line (serde's messages name neither the table nor
//! the allowed range).

use crate::model::{ContactProfile, Films, Model, Options, Physical};
use crate::observe::Diagnostics;
use crate::stepping::{ContactEvents, Stepping};
use std::fmt;
use std::path::{Path, PathBuf};
use toml::{Table, Value};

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
    fn ok(self, x: f64) -> bool {
        x.is_finite()
            && match self {
                Check::Positive => x > 0.0,
                Check::NonNegative => x >= 0.0,
                Check::PositiveInteger => x >= 1.0 && x.fract() == 0.0 && x <= 1e6,
                Check::Range(a, b) => x >= a && x <= b,
                Check::Open(a, b) => x > a && x < b,
            }
    }
    fn describe(self) -> String {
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

macro_rules! param {
    ($table:literal, $key:ident, $unit:literal, $check:expr, $help:literal) => {
        ParamSpec {
            table: $table,
            key: stringify!($key),
            unit: $unit,
            check: $check,
            help: $help,
            field: |p: &mut Physical| &mut p.$key,
        }
    };
}

/// Every scalar parameter, in CSV-column order of preference.
pub static PARAMS: &[ParamSpec] = &[
    param!(
        "lubricant",
        viscosity,
        "Pa s",
        Check::Positive,
        "lubricant viscosity η"
    ),
    param!(
        "lubricant",
        film_width,
        "m",
        Check::Positive,
        "film width 2a"
    ),
    param!(
        "lubricant",
        roughness,
        "m",
        Check::Positive,
        "composite roughness h_min (film saturation)"
    ),
    param!(
        "gear",
        teeth_pinion,
        "",
        Check::PositiveInteger,
        "pinion teeth z_p"
    ),
    param!(
        "gear",
        teeth_gear,
        "",
        Check::PositiveInteger,
        "gear teeth z_g"
    ),
    param!("gear", module, "m", Check::Positive, "module m"),
    param!(
        "gear",
        pressure_angle_deg,
        "deg",
        Check::Open(0.0, 90.0),
        "pressure angle φ"
    ),
    param!("gear", face_width, "m", Check::Positive, "face width w"),
    param!(
        "gear",
        base_radius_pinion,
        "m",
        Check::Positive,
        "base radius r_p"
    ),
    param!(
        "gear",
        base_radius_gear,
        "m",
        Check::Positive,
        "base radius r_g"
    ),
    param!(
        "gear",
        inertia_pinion,
        "kg m^2",
        Check::Positive,
        "moment of inertia I_p"
    ),
    param!(
        "gear",
        inertia_gear,
        "kg m^2",
        Check::Positive,
        "moment of inertia I_g"
    ),
    param!("gear", backlash, "m", Check::Positive, "total backlash 2b"),
    param!(
        "gear",
        mesh_stiffness,
        "N/m",
        Check::Positive,
        "mean mesh stiffness k_m"
    ),
    param!(
        "gear",
        contact_ratio,
        "",
        Check::Range(1.0, 2.0),
        "contact ratio ε"
    ),
    param!(
        "gear",
        damping_ratio,
        "",
        Check::NonNegative,
        "mesh damping ratio ζ"
    ),
    param!(
        "gear",
        torque,
        "N m",
        Check::NonNegative,
        "input torque T_d"
    ),
    param!(
        "gear",
        friction,
        "",
        Check::NonNegative,
        "Coulomb friction coefficient μ"
    ),
];

pub fn param_spec(key: &str) -> Option<&'static ParamSpec> {
    PARAMS.iter().find(|s| s.key == key)
}

/// The config's keys beyond the physical scalars of `PARAMS` (which carry
/// their own table): (table, key), "" the top level. With PARAMS this is
/// every key a config may hold outside the axis tables (`[grid]`, and
/// `[sweep]` beyond its own two): the unknown-key messages list a table's
/// keys from here, and tests/config_reference.rs keeps the README's config
/// reference equal to the two lists.
pub static KEYS: &[(&str, &str)] = &[
    ("", "model"),
    ("", "gear"),
    ("", "lubricant"),
    ("", "simulation"),
    ("", "diagnostics"),
    ("", "grid"),
    ("", "sweep"),
    ("", "branches"),
    ("", "starts"),
    ("gear", "pitch_point"),
    ("lubricant", "films"),
    ("lubricant", "film_in_contact"),
    ("simulation", "dt"),
    ("simulation", "discard"),
    ("simulation", "average"),
    ("simulation", "substeps"),
    ("simulation", "contact_profile"),
    ("simulation", "precision"),
    ("simulation", "chunk_samples"),
    ("simulation", "stepping"),
    ("simulation", "contact_events"),
    ("diagnostics", "poincare_points"),
    ("diagnostics", "harmonics"),
    ("diagnostics", "lyapunov"),
    ("diagnostics", "lyapunov_offset"),
    ("diagnostics", "observers"),
    ("diagnostics", "orbits"),
    ("starts", "count"),
    ("starts", "dte_range"),
    ("starts", "rate_range"),
    ("starts", "phase_range"),
    ("starts", "seed"),
    ("sweep", "directions"),
    ("sweep", "overlap_tolerance"),
    ("branches", "max_period"),
    ("branches", "step_rpm"),
    ("branches", "metrics"),
];

/// The keys of one table: its physical scalars, then the rest, in the
/// lists' order.
pub fn keys_of(table: &str) -> Vec<&'static str> {
    PARAMS
        .iter()
        .filter(|s| s.table == table)
        .map(|s| s.key)
        .chain(KEYS.iter().filter(|k| k.0 == table).map(|k| k.1))
        .collect()
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    F32,
    F64,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum Substeps {
    Auto,
    Fixed(u32),
}

#[derive(Clone, Debug, serde::Serialize)]
pub struct Simulation {
    pub dt: f64,
    pub discard: u32,
    pub average: u32,
    pub substeps: Substeps,
    pub precision: Precision,
    /// GPU samples per dispatch; None: the largest the loop cap allows
    pub chunk_samples: Option<u32>,
    pub stepping: Stepping,
    /// contact entry and exit located inside each step, or stepped across
    pub contact_events: ContactEvents,
    /// `[diagnostics]`
    pub diag: Diagnostics,
    /// keep every row's section points (`--poincare`), not only its period
    /// and spread. A run's setting, never the file's: a loaded config has
    /// it false, and a command asks for it (`engine::Asks`) on the
    /// settings it passes to the engine, not on the user's config
    pub keep_sections: bool,
    /// keep a periodic row's orbit (its last `period` section points: the
    /// attractor census compares orbits); a run's setting, as above
    pub keep_orbit: bool,
}

impl Simulation {
    /// Samples a speed takes: the discarded ones and the averaged ones (a
    /// valid config keeps the sum within 32 bits).
    pub fn samples_per_point(&self) -> u64 {
        self.discard as u64 + self.average as u64
    }
}

impl Default for Simulation {
    fn default() -> Self {
        Simulation {
            dt: 1e-5,
            discard: 100_000,
            average: 20_000,
            substeps: Substeps::Auto,
            precision: Precision::F32,
            chunk_samples: None,
            stepping: Stepping::MeshLocked,
            contact_events: ContactEvents::Located,
            diag: Diagnostics::default(),
            keep_sections: false,
            keep_orbit: false,
        }
    }
}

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

struct Ctx<'a> {
    file: &'a str,
}

impl Ctx<'_> {
    fn err(&self, table: &str, key: &str, message: impl Into<String>) -> ConfigError {
        ConfigError {
            file: self.file.to_string(),
            key: if table.is_empty() {
                key.to_string()
            } else {
                format!("[{table}] {key}")
            },
            message: message.into(),
        }
    }
}

fn show(v: &Value) -> String {
    let s = v.to_string();
    if s.len() > 60 {
        format!("{}…", &s[..60])
    } else {
        s
    }
}

fn type_name(v: &Value) -> &'static str {
    match v {
        Value::String(_) => "a string",
        Value::Integer(_) => "an integer",
        Value::Float(_) => "a number",
        Value::Boolean(_) => "a boolean",
        Value::Datetime(_) => "a date",
        Value::Array(_) => "a list",
        Value::Table(_) => "a table",
    }
}

fn number(c: &Ctx, table: &str, key: &str, v: &Value) -> Result<f64, ConfigError> {
    match v {
        Value::Float(x) => Ok(*x),
        Value::Integer(i) => Ok(*i as f64),
        _ => Err(c.err(
            table,
            key,
            format!("expected a number, found {} ({})", type_name(v), show(v)),
        )),
    }
}

fn checked(c: &Ctx, table: &str, spec: &ParamSpec, v: &Value) -> Result<f64, ConfigError> {
    let x = number(c, table, spec.key, v)?;
    if !spec.check.ok(x) {
        let unit = if spec.unit.is_empty() {
            String::new()
        } else {
            format!(" ({})", spec.unit)
        };
        return Err(c.err(
            table,
            spec.key,
            format!(
                "{x} is not allowed: {} must be {}{unit}",
                spec.help,
                spec.check.describe()
            ),
        ));
    }
    Ok(x)
}

fn integer(c: &Ctx, table: &str, key: &str, v: &Value, min: i64) -> Result<u32, ConfigError> {
    match v {
        Value::Integer(i) if *i >= min && *i <= u32::MAX as i64 => Ok(*i as u32),
        Value::Integer(i) => Err(c.err(
            table,
            key,
            format!(
                "{i} is not allowed: must be a whole number in [{min}, {}]",
                u32::MAX
            ),
        )),
        _ => Err(c.err(
            table,
            key,
            format!(
                "expected a whole number >= {min}, found {} ({})",
                type_name(v),
                show(v)
            ),
        )),
    }
}

fn string<'v>(
    c: &Ctx,
    table: &str,
    key: &str,
    v: &'v Value,
    allowed: &[&str],
) -> Result<&'v str, ConfigError> {
    match v {
        Value::String(s) if allowed.contains(&s.as_str()) => Ok(s),
        _ => Err(c.err(
            table,
            key,
            format!(
                "{} is not allowed: expected one of {}{}",
                show(v),
                allowed
                    .iter()
                    .map(|a| format!("\"{a}\""))
                    .collect::<Vec<_>>()
                    .join(", "),
                v.as_str()
                    .and_then(|s| did_you_mean(s, allowed))
                    .map(|a| format!(" (did you mean \"{a}\"?)"))
                    .unwrap_or_default()
            ),
        )),
    }
}

fn sub_table<'t>(c: &Ctx, root: &'t Table, name: &str) -> Result<Option<&'t Table>, ConfigError> {
    match root.get(name) {
        None => Ok(None),
        Some(Value::Table(t)) => Ok(Some(t)),
        Some(v) => Err(c.err(
            "",
            name,
            format!("expected a table [{name}], found {}", type_name(v)),
        )),
    }
}

fn unknown(c: &Ctx, table: &str, key: &str, allowed: &[&str]) -> ConfigError {
    c.err(
        table,
        key,
        format!(
            "unknown key;{} allowed here: {}",
            did_you_mean(key, allowed)
                .map(|s| format!(" did you mean {s}?"))
                .unwrap_or_default(),
            allowed.join(", ")
        ),
    )
}

/// Edits (insertions, deletions, substitutions, case ignored) from a to b.
fn edit_distance(a: &str, b: &str) -> usize {
    let a: Vec<char> = a.to_lowercase().chars().collect();
    let b: Vec<char> = b.to_lowercase().chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.iter().enumerate() {
        let mut diag = row[0];
        row[0] = i + 1;
        for (j, cb) in b.iter().enumerate() {
            let up = row[j + 1];
            row[j + 1] = (diag + (ca != cb) as usize).min(up + 1).min(row[j] + 1);
            diag = up;
        }
    }
    row[b.len()]
}

/// The allowed word a misspelt one most likely meant: the nearest by edits,
/// when it is within a third of the word's length (at least one edit), or
/// the one the word is a part of (`visc` for `viscosity`); None when nothing
/// is that close, so a suggestion is never a guess.
fn did_you_mean<'a>(word: &str, allowed: &[&'a str]) -> Option<&'a str> {
    let w = word.to_lowercase();
    let (best, d) = allowed
        .iter()
        .map(|a| (*a, edit_distance(word, a)))
        .min_by_key(|&(_, d)| d)?;
    if d <= (w.chars().count() / 3).max(1) {
        return Some(best);
    }
    let mut part = allowed
        .iter()
        .filter(|a| w.len() >= 3 && a.to_lowercase().contains(&w));
    match (part.next(), part.next()) {
        (Some(a), None) => Some(a),
        _ => None,
    }
}

const MODEL_NAMES: [&str; 4] = ["DNF", "DWF", "MNF", "MWF"];

fn parse_model(c: &Ctx, table: &str, key: &str, v: &Value) -> Result<Model, ConfigError> {
    Ok(Model::parse(string(c, table, key, v, &MODEL_NAMES)?).expect("checked above"))
}

/// An axis: a list, `{ from, to, count }` (linear) or `{ from, to, ratio }`
/// (geometric, from·q^j while <= to).
fn numeric_axis(c: &Ctx, table: &str, key: &str, v: &Value) -> Result<Vec<f64>, ConfigError> {
    let vals = match v {
        Value::Array(a) => {
            if a.is_empty() {
                return Err(c.err(table, key, "the axis is empty: give at least one value"));
            }
            a.iter()
                .map(|x| number(c, table, key, x))
                .collect::<Result<Vec<_>, _>>()?
        }
        Value::Float(_) | Value::Integer(_) => vec![number(c, table, key, v)?],
        Value::Table(t) => {
            let allowed = ["from", "to", "count", "ratio"];
            for k in t.keys() {
                if !allowed.contains(&k.as_str()) {
                    return Err(c.err(table, &format!("{key}.{k}"), format!("unknown key;{} an axis table has from, to and count (linear) or ratio (geometric)", did_you_mean(k, &allowed).map(|s| format!(" did you mean {s}?")).unwrap_or_default())));
                }
            }
            let get = |k: &str| -> Result<f64, ConfigError> {
                let x = t.get(k).ok_or_else(|| {
                    c.err(
                        table,
                        key,
                        format!("missing `{k}`: an axis table needs from, to and count or ratio"),
                    )
                })?;
                let x = number(c, table, &format!("{key}.{k}"), x)?;
                if !x.is_finite() {
                    return Err(c.err(table, &format!("{key}.{k}"), "must be finite"));
                }
                Ok(x)
            };
            let from = get("from")?;
            let to = get("to")?;
            if to < from {
                return Err(c.err(table, key, format!("reversed axis: from = {from} > to = {to}; give from <= to (direction is set elsewhere)")));
            }
            match (t.get("count"), t.get("ratio")) {
                (Some(n), None) => {
                    let n = integer(c, table, &format!("{key}.count"), n, 1)?;
                    if n > 1_000_000 {
                        return Err(c.err(
                            table,
                            &format!("{key}.count"),
                            "at most 1,000,000 values per axis",
                        ));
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
                    if q <= 1.0 {
                        return Err(c.err(
                            table,
                            &format!("{key}.ratio"),
                            format!("{q} is not allowed: a geometric axis needs ratio > 1"),
                        ));
                    }
                    if from <= 0.0 {
                        return Err(c.err(
                            table,
                            &format!("{key}.from"),
                            "a geometric axis needs from > 0",
                        ));
                    }
                    let mut out = vec![];
                    let mut j = 0;
                    loop {
                        let x = from * q.powi(j);
                        if x > to * (1.0 + 1e-12) {
                            break;
                        }
                        if out.len() >= 1_000_000 {
                            return Err(c.err(table, &format!("{key}.ratio"), "this ratio gives more than 1,000,000 values; use a larger ratio or a narrower range"));
                        }
                        out.push(x);
                        j += 1;
                    }
                    out
                }
                _ => {
                    return Err(c.err(
                        table,
                        key,
                        "give exactly one of `count` (linear) or `ratio` (geometric)",
                    ));
                }
            }
        }
        _ => {
            return Err(c.err(
                table,
                key,
                format!(
                    "expected a list, a number or {{ from, to, count|ratio }}, found {}",
                    type_name(v)
                ),
            ));
        }
    };
    for x in &vals {
        if !x.is_finite() {
            return Err(c.err(
                table,
                key,
                format!("{x} is not allowed: axis values must be finite"),
            ));
        }
    }
    Ok(vals)
}

fn parse_axes(c: &Ctx, table: &str, t: &Table, skip: &[&str]) -> Result<Vec<Axis>, ConfigError> {
    let mut axes = vec![];
    for (k, v) in t {
        if skip.contains(&k.as_str()) {
            continue;
        }
        if k == "speed_rpm" {
            let vals = numeric_axis(c, table, k, v)?;
            for &x in &vals {
                if !(x > 0.0) {
                    return Err(c.err(
                        table,
                        k,
                        format!("{x} is not allowed: speeds must be positive (rpm)"),
                    ));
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
                    .map(|m| parse_model(c, table, k, m))
                    .collect::<Result<Vec<_>, _>>()?,
                Value::Array(_) => {
                    return Err(c.err(table, k, "the axis is empty: give at least one model"));
                }
                other => vec![parse_model(c, table, k, other)?],
            };
            axes.push(Axis {
                key: AxisKey::Model,
                values: AxisValues::Models(list),
            });
        } else if let Some(spec) = param_spec(k) {
            let vals = numeric_axis(c, table, k, v)?;
            for x in &vals {
                checked(c, table, spec, &Value::Float(*x))?;
            }
            axes.push(Axis {
                key: AxisKey::Param(spec.key),
                values: AxisValues::Numbers(vals),
            });
        } else {
            let mut allowed: Vec<&str> = vec!["speed_rpm", "model"];
            allowed.extend(skip.iter().copied());
            allowed.extend(PARAMS.iter().map(|s| s.key));
            return Err(unknown(c, table, k, &allowed));
        }
    }
    // speed first, then file order (toml tables iterate sorted; order for the
    // CSV is fixed by the writer anyway)
    axes.sort_by_key(|a| !matches!(a.key, AxisKey::Speed));
    Ok(axes)
}

pub fn parse_str(text: &str, file: &str) -> Result<Config, ConfigError> {
    let c = Ctx { file };
    let root: Table = text.parse::<Table>().map_err(|e| {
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
    })?;

    let top = keys_of("");
    for k in root.keys() {
        if !top.contains(&k.as_str()) {
            return Err(unknown(&c, "", k, &top));
        }
    }
    let mut phys = Physical::default();
    let mut opt = Options::default();
    if let Some(v) = root.get("model") {
        opt.model = parse_model(&c, "", "model", v)?;
    }
    for table in ["gear", "lubricant"] {
        let Some(t) = sub_table(&c, &root, table)? else {
            continue;
        };
        for (k, v) in t {
            if let Some(spec) = param_spec(k).filter(|s| s.table == table) {
                *(spec.field)(&mut phys) = checked(&c, table, spec, v)?;
            } else if table == "gear" && k == "pitch_point" {
                let x = number(&c, table, k, v)?;
                if !(x.is_finite() && x > 0.0) {
                    return Err(c.err(table, k, format!("{x} is not allowed: the pitch point s_p must be a positive distance from A along the line of action (m)")));
                }
                phys.pitch_point = Some(x);
            } else if table == "lubricant" && k == "films" {
                opt.films = if string(&c, table, k, v, &["drive", "both"])? == "drive" {
                    Films::Drive
                } else {
                    Films::Both
                };
            } else if table == "lubricant" && k == "film_in_contact" {
                opt.film_in_contact = v.as_bool().ok_or_else(|| {
                    c.err(
                        table,
                        k,
                        format!("expected true or false, found {}", type_name(v)),
                    )
                })?;
            } else {
                return Err(unknown(&c, table, k, &keys_of(table)));
            }
        }
    }
    let mut sim = Simulation::default();
    if let Some(t) = sub_table(&c, &root, "simulation")? {
        let tb = "simulation";
        for (k, v) in t {
            match k.as_str() {
                "dt" => {
                    let x = number(&c, tb, k, v)?;
                    if !(x.is_finite() && x > 0.0 && x <= 1e-2) {
                        return Err(c.err(tb, k, format!("{x} is not allowed: the sample interval must be positive and at most 0.01 (s)")));
                    }
                    sim.dt = x;
                }
                "discard" => sim.discard = integer(&c, tb, k, v, 0)?,
                "average" => sim.average = integer(&c, tb, k, v, 1)?,
                "substeps" => sim.substeps = match v {
                    Value::String(s) if s == "auto" => Substeps::Auto,
                    Value::Integer(_) => {
                        let n = integer(&c, tb, k, v, 1)?;
                        if n > 1000 {
                            return Err(c.err(tb, k, format!("{n} is not allowed: substeps must be \"auto\" or a whole number in [1, 1000]")));
                        }
                        Substeps::Fixed(n)
                    }
                    _ => return Err(c.err(
                        tb,
                        k,
                        format!(
                            "{} is not allowed: expected \"auto\" or a whole number in [1, 1000]",
                            show(v)
                        ),
                    )),
                },
                "contact_profile" => {
                    opt.profile = if string(&c, tb, k, v, &["exact", "fourier30"])? == "exact" {
                        ContactProfile::Exact
                    } else {
                        ContactProfile::Fourier30
                    };
                }
                "precision" => {
                    sim.precision = if string(&c, tb, k, v, &["f32", "f64"])? == "f32" {
                        Precision::F32
                    } else {
                        Precision::F64
                    };
                }
                "chunk_samples" => sim.chunk_samples = Some(integer(&c, tb, k, v, 1)?),
                "stepping" => {
                    sim.stepping = if string(&c, tb, k, v, &["sample-locked", "mesh-locked"])?
                        == "sample-locked"
                    {
                        Stepping::SampleLocked
                    } else {
                        Stepping::MeshLocked
                    };
                }
                "contact_events" => {
                    sim.contact_events =
                        if string(&c, tb, k, v, &["located", "stepped"])? == "located" {
                            ContactEvents::Located
                        } else {
                            ContactEvents::Stepped
                        };
                }
                _ => {
                    return Err(unknown(&c, tb, k, &keys_of(tb)));
                }
            }
        }
    }
    sim.diag = parse_diagnostics(&c, &root)?;
    if sim.diag.orbits && sim.stepping != Stepping::MeshLocked {
        return Err(c.err(
            "diagnostics",
            "orbits",
            "needs [simulation] stepping = \"mesh-locked\": an orbit is a fixed point of the map at mesh phase 0, which is a step boundary only when the steps are locked to the mesh cycle (sample-locked steps cross it anywhere in a step)".to_string(),
        ));
    }
    if sim.diag.orbits && sim.diag.poincare_points == 0 {
        return Err(c.err(
            "diagnostics",
            "orbits",
            "needs the section (poincare_points >= 2): the orbits are seeded by the period it finds".to_string(),
        ));
    }
    let starts = parse_starts(&c, &root)?;
    if sim.discard as u64 + sim.average as u64 > u32::MAX as u64 {
        return Err(c.err(
            "simulation",
            "discard",
            "discard + average must fit in 32 bits",
        ));
    }

    let grid = match sub_table(&c, &root, "grid")? {
        None => None,
        Some(t) => {
            let axes = parse_axes(&c, "grid", t, &[])?;
            if !axes.iter().any(|a| a.key == AxisKey::Speed) {
                return Err(c.err(
                    "grid",
                    "speed_rpm",
                    "missing: a grid needs a speed axis, e.g. speed_rpm = [1217.0, 3011.0]",
                ));
            }
            Some(axes)
        }
    };
    let sweep = match sub_table(&c, &root, "sweep")? {
        None => None,
        Some(t) => {
            let tb = "sweep";
            let sv = t.get("speed_rpm").ok_or_else(|| {
                c.err(
                    tb,
                    "speed_rpm",
                    "missing: a sweep needs speed_rpm = { from, to, ratio }",
                )
            })?;
            if !matches!(sv, Value::Table(st) if st.contains_key("ratio")) {
                return Err(c.err(tb, "speed_rpm", "a sweep's speeds must be geometric: speed_rpm = { from, to, ratio } with ratio > 1"));
            }
            let speeds = numeric_axis(&c, tb, "speed_rpm", sv)?;
            let mut directions = vec![Direction::Up, Direction::Down];
            if let Some(v) = t.get("directions") {
                let a = v.as_array().filter(|a| !a.is_empty()).ok_or_else(|| {
                    c.err(
                        tb,
                        "directions",
                        "expected a non-empty list of \"up\" and/or \"down\"",
                    )
                })?;
                directions = a
                    .iter()
                    .map(|d| {
                        Ok(
                            if string(&c, tb, "directions", d, &["up", "down"])? == "up" {
                                Direction::Up
                            } else {
                                Direction::Down
                            },
                        )
                    })
                    .collect::<Result<Vec<_>, ConfigError>>()?;
                directions.dedup();
            }
            let mut overlap_tolerance = 0.1;
            if let Some(v) = t.get("overlap_tolerance") {
                let x = number(&c, tb, "overlap_tolerance", v)?;
                if !(x.is_finite() && x > 0.0) {
                    return Err(c.err(
                        tb,
                        "overlap_tolerance",
                        format!("{x} is not allowed: a positive relative difference, e.g. 0.1"),
                    ));
                }
                overlap_tolerance = x;
            }
            let mut own = vec!["speed_rpm"];
            own.extend(keys_of(tb));
            let axes = parse_axes(&c, tb, t, &own)?;
            Some(SweepSpec {
                speeds,
                directions,
                overlap_tolerance,
                axes,
            })
        }
    };
    let branches = match sub_table(&c, &root, "branches")? {
        None => None,
        Some(t) => Some(parse_branches(&c, t)?),
    };
    let cfg = Config {
        file: PathBuf::from(file),
        phys,
        opt,
        sim,
        grid,
        sweep,
        branches,
        starts,
        raw: root,
    };
    validate_instance(&cfg, &cfg.phys, None)?;
    Ok(cfg)
}

fn parse_branches(c: &Ctx, t: &Table) -> Result<BranchesSpec, ConfigError> {
    let tb = "branches";
    let range_msg = "expected { from, to } in rpm, 0 < from < to";
    let sv = t.get("speed_rpm").ok_or_else(|| {
        c.err(
            tb,
            "speed_rpm",
            "missing: branches need speed_rpm = { from, to }",
        )
    })?;
    let st = sv
        .as_table()
        .filter(|st| st.len() == 2 && st.contains_key("from") && st.contains_key("to"))
        .ok_or_else(|| c.err(tb, "speed_rpm", range_msg))?;
    let from = number(c, tb, "speed_rpm", &st["from"])?;
    let to = number(c, tb, "speed_rpm", &st["to"])?;
    if !(from > 0.0 && to > from && to.is_finite()) {
        return Err(c.err(
            tb,
            "speed_rpm",
            format!("{{ from = {from}, to = {to} }}: {range_msg}"),
        ));
    }
    let mut max_period = 4;
    if let Some(v) = t.get("max_period") {
        let x = number(c, tb, "max_period", v)?;
        if !((1.0..=64.0).contains(&x) && x.fract() == 0.0) {
            return Err(c.err(
                tb,
                "max_period",
                format!("{x} is not allowed: a whole number of mesh cycles, 1 to 64"),
            ));
        }
        max_period = x as u32;
    }
    let mut step_rpm = [0.01, 20.0];
    if let Some(v) = t.get("step_rpm") {
        let msg = "expected { min, max } in rpm, 0 < min <= max";
        let st = v
            .as_table()
            .filter(|st| st.len() == 2 && st.contains_key("min") && st.contains_key("max"))
            .ok_or_else(|| c.err(tb, "step_rpm", msg))?;
        let (lo, hi) = (
            number(c, tb, "step_rpm", &st["min"])?,
            number(c, tb, "step_rpm", &st["max"])?,
        );
        if !(lo > 0.0 && hi >= lo && hi.is_finite()) {
            return Err(c.err(
                tb,
                "step_rpm",
                format!("{{ min = {lo}, max = {hi} }}: {msg}"),
            ));
        }
        step_rpm = [lo, hi];
    }
    let window_metrics = match t.get("metrics") {
        Some(v) => string(c, tb, "metrics", v, &["window", "orbit"])? == "window",
        None => true,
    };
    let mut own = vec!["speed_rpm"];
    own.extend(keys_of(tb));
    let axes = parse_axes(c, tb, t, &own)?;
    Ok(BranchesSpec {
        from,
        to,
        max_period,
        step_rpm,
        window_metrics,
        axes,
    })
}

fn parse_starts(c: &Ctx, root: &Table) -> Result<Starts, ConfigError> {
    let mut st = Starts::default();
    let Some(t) = sub_table(c, root, "starts")? else {
        return Ok(st);
    };
    let tb = "starts";
    let range = |k: &str, v: &Value| -> Result<[f64; 2], ConfigError> {
        let a = v
            .as_array()
            .filter(|a| a.len() == 2)
            .ok_or_else(|| c.err(tb, k, format!("expected [lo, hi], found {}", type_name(v))))?;
        let (lo, hi) = (number(c, tb, k, &a[0])?, number(c, tb, k, &a[1])?);
        if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
            return Err(c.err(
                tb,
                k,
                format!("[{lo}, {hi}] is not allowed: finite, lo <= hi"),
            ));
        }
        Ok([lo, hi])
    };
    for (k, v) in t {
        match k.as_str() {
            "count" => {
                let n = integer(c, tb, k, v, 1)?;
                if n > MAX_STARTS {
                    return Err(c.err(
                        tb,
                        k,
                        format!("{n} is not allowed: 1..={MAX_STARTS} starts per operating point"),
                    ));
                }
                st.count = n;
            }
            "dte_range" => {
                let r = range(k, v)?;
                if r[0].abs().max(r[1].abs()) > 0.1 {
                    return Err(c.err(tb, k, format!("[{}, {}] is not allowed: a deviation from the static DTE in metres, within ±0.1 m", r[0], r[1])));
                }
                st.dte_range = Some(r);
            }
            "rate_range" => {
                let r = range(k, v)?;
                if r[0].abs().max(r[1].abs()) > 1e3 {
                    return Err(c.err(
                        tb,
                        k,
                        format!(
                            "[{}, {}] is not allowed: a DTE rate in m/s, within ±1000",
                            r[0], r[1]
                        ),
                    ));
                }
                st.rate_range = Some(r);
            }
            "phase_range" => {
                let r = range(k, v)?;
                if r[0] < 0.0 || r[1] > 1.0 {
                    return Err(c.err(
                        tb,
                        k,
                        format!(
                            "[{}, {}] is not allowed: mesh phases in cycles, within [0, 1]",
                            r[0], r[1]
                        ),
                    ));
                }
                st.phase_range = r;
            }
            "seed" => {
                st.seed = match v {
                    Value::Integer(i) if *i >= 0 => *i as u64,
                    _ => {
                        return Err(c.err(
                            tb,
                            k,
                            format!("expected a whole number >= 0, found {v}"),
                        ));
                    }
                };
            }
            _ => {
                return Err(unknown(c, tb, k, &keys_of(tb)));
            }
        }
    }
    Ok(st)
}

fn parse_diagnostics(c: &Ctx, root: &Table) -> Result<Diagnostics, ConfigError> {
    let mut d = Diagnostics::default();
    let Some(t) = sub_table(c, root, "diagnostics")? else {
        return Ok(d);
    };
    let tb = "diagnostics";
    let max_points = crate::observe::poincare::MAX_POINTS;
    for (k, v) in t {
        match k.as_str() {
            "poincare_points" => {
                let n = integer(c, tb, k, v, 0)?;
                if n == 1 || n > max_points {
                    return Err(c.err(tb, k, format!("{n} is not allowed: 0 (no section) or 2..={max_points} section points per operating point")));
                }
                d.poincare_points = n;
            }
            "harmonics" => {
                let a = v.as_array().ok_or_else(|| {
                    c.err(
                        tb,
                        k,
                        format!(
                            "expected a list of mesh orders, e.g. [0.5, 1, 2, 3], found {}",
                            type_name(v)
                        ),
                    )
                })?;
                let mut hs = vec![];
                for x in a {
                    let h = number(c, tb, k, x)?;
                    let m = 4.0 * h;
                    if !(h > 0.0 && h <= 8.0 && m == m.round()) {
                        return Err(c.err(tb, k, format!("{h} is not allowed: a mesh order k with 0 < k <= 8 and 4k a whole number (0.25, 0.5, 1, 1.5, ...)")));
                    }
                    if hs.contains(&h) {
                        return Err(c.err(tb, k, format!("{h} is listed twice")));
                    }
                    hs.push(h);
                }
                if hs.len() > crate::observe::orders::MAX_ORDERS {
                    return Err(c.err(
                        tb,
                        k,
                        format!(
                            "{} orders are not allowed: at most {}",
                            hs.len(),
                            crate::observe::orders::MAX_ORDERS
                        ),
                    ));
                }
                d.harmonics = hs;
            }
            "lyapunov" => {
                d.lyapunov = v.as_bool().ok_or_else(|| {
                    c.err(
                        tb,
                        k,
                        format!("expected true or false, found {}", type_name(v)),
                    )
                })?;
            }
            "lyapunov_offset" => {
                let x = number(c, tb, k, v)?;
                // the kernel reads it as an f32: a normal one, and far below
                // any attractor's size
                if !(1e-30..=1e-5).contains(&x) {
                    return Err(c.err(tb, k, format!("{x} is not allowed: an offset d0 in DTE (m) with 1e-30 <= d0 <= 1e-5 (defaults: {:e} in f32, {:e} in f32 with contact events located, {:e} in f64)", crate::observe::lyapunov::OFFSET_F32, crate::observe::lyapunov::OFFSET_F32_LOCATED, crate::observe::lyapunov::OFFSET_F64)));
                }
                d.lyapunov_offset = Some(x);
            }
            "orbits" => {
                d.orbits = v.as_bool().ok_or_else(|| {
                    c.err(
                        tb,
                        k,
                        format!("expected true or false, found {}", type_name(v)),
                    )
                })?;
            }
            "observers" => {
                let known = crate::observe::plugins::names();
                let a = v.as_array().ok_or_else(|| {
                    c.err(
                        tb,
                        k,
                        format!(
                            "expected a list of observer names ({}), found {}",
                            known.join(", "),
                            type_name(v)
                        ),
                    )
                })?;
                let mut on: Vec<String> = vec![];
                for x in a {
                    let name = x.as_str().ok_or_else(|| {
                        c.err(
                            tb,
                            k,
                            format!("expected an observer's name, found {}", type_name(x)),
                        )
                    })?;
                    if !known.contains(&name) {
                        return Err(c.err(
                            tb,
                            k,
                            format!(
                                "\"{name}\" is not an observer{}: these are {}",
                                did_you_mean(name, &known)
                                    .map(|s| format!(" (did you mean \"{s}\"?)"))
                                    .unwrap_or_default(),
                                known.join(", ")
                            ),
                        ));
                    }
                    if on.iter().any(|o| o == name) {
                        return Err(c.err(tb, k, format!("\"{name}\" is listed twice")));
                    }
                    on.push(name.to_string());
                }
                d.observers = on;
            }
            _ => {
                return Err(unknown(c, tb, k, &keys_of(tb)));
            }
        }
    }
    Ok(d)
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
    let c = Ctx {
        file: &cfg.file.to_string_lossy(),
    };
    if p.roughness >= 0.5 * p.backlash {
        return Err(c.err("lubricant", "roughness", format!("{} is not allowed: the film saturates below h_min, which must be less than backlash / 2 = {}", p.roughness, 0.5 * p.backlash)));
    }
    let d = p.derived();
    if let Some(sp) = p.pitch_point
        && !(sp < p.contact_ratio * d.base_pitch)
    {
        return Err(c.err("gear", "pitch_point", format!("{sp} is not allowed: the pitch point must lie on the path of contact, below contact_ratio * base pitch = {}", p.contact_ratio * d.base_pitch)));
    }
    // radii of curvature stay positive over the whole path (with margin for the
    // overshoot of the fourier30 series)
    let (r0p, r0g) = p.rho0();
    let (lo, hi) = (-0.1 * d.base_pitch, (p.contact_ratio + 0.1) * d.base_pitch);
    if r0p + lo <= 0.0 || r0g - hi <= 0.0 {
        return Err(c.err("gear", "base_radius_pinion", format!("the geometry puts the path of contact outside the base circles (radius of curvature <= 0 within the path): check base radii ({}, {}), pressure angle {} deg, module {} and pitch_point", p.base_radius_pinion, p.base_radius_gear, p.pressure_angle_deg, p.module)));
    }
    if let Some(rpm) = rpm {
        let fm_dt = p.teeth_pinion * rpm / 60.0 * cfg.sim.dt;
        if fm_dt > 0.5 {
            return Err(c.err("grid", "speed_rpm", format!("{rpm} rpm is not allowed with dt = {}: fewer than two samples per mesh cycle (f_m·dt = {fm_dt:.3} > 0.5)", cfg.sim.dt)));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edit_distance_counts_edits() {
        assert_eq!(edit_distance("viscosity", "viscosity"), 0);
        assert_eq!(edit_distance("viscosty", "viscosity"), 1);
        assert_eq!(edit_distance("Backlash", "backlash"), 0);
        assert_eq!(edit_distance("", "abc"), 3);
        assert_eq!(edit_distance("kitten", "sitting"), 3);
    }

    #[test]
    fn a_suggestion_is_near_or_nothing() {
        let allowed = ["dt", "discard", "average", "substeps", "stepping"];
        assert_eq!(did_you_mean("substep", &allowed), Some("substeps"));
        assert_eq!(did_you_mean("averge", &allowed), Some("average"));
        assert_eq!(did_you_mean("dT", &allowed), Some("dt"));
        assert_eq!(did_you_mean("disc", &allowed), Some("discard"));
        // far from everything, or a part of two: no guess
        assert_eq!(did_you_mean("torque", &allowed), None);
        assert_eq!(did_you_mean("step", &allowed), None);
    }

    /// Each kind of misspelling through the parser: the key or value it
    /// meant, in the message that is otherwise the one without a guess.
    #[test]
    fn config_errors_say_what_was_meant() {
        let cases = [
            (
                "[lubricant]\nviscosty = 0.1\n",
                "[lubricant] viscosty",
                Some("did you mean viscosity?"),
            ),
            (
                "[simulaton]\ndt = 1e-5\n",
                "simulaton",
                Some("did you mean simulation?"),
            ),
            (
                "[simulation]\nstepping = \"meshlocked\"\n",
                "[simulation] stepping",
                Some("(did you mean \"mesh-locked\"?)"),
            ),
            (
                "[grid]\nspeed_rmp = [1000.0]\n",
                "[grid] speed_rmp",
                Some("did you mean speed_rpm?"),
            ),
            (
                "[grid]\nspeed_rpm = { from = 1000.0, too = 2000.0, count = 3 }\n",
                "[grid] speed_rpm.too",
                Some("did you mean to?"),
            ),
            ("[gear]\nzzzz = 1.0\n", "[gear] zzzz", None),
        ];
        for (text, key, hint) in cases {
            let e = parse_str(text, "t.toml").expect_err(text);
            let shown = e.to_string();
            assert!(shown.contains(key), "{shown}");
            match hint {
                Some(h) => assert!(shown.contains(h), "{shown}"),
                None => assert!(!shown.contains("did you mean"), "{shown}"),
            }
        }
        // without a guess the message is what it was
        let e = parse_str("[gear]\nzzzz = 1.0\n", "t.toml").unwrap_err();
        assert!(
            e.message.starts_with("unknown key; allowed here: "),
            "{}",
            e.message
        );
    }
}
