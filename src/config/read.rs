//! Reading one value: where it is, what kind it is, whether it is allowed,
//! and the one-line message when it is not.

use super::ConfigError;
use super::params::ParamSpec;
use crate::model::Model;
use toml::{Table, Value};

/// A value's place in the config: the file, `[table] key` (`key` alone at
/// the top level).
#[derive(Clone, Copy)]
pub struct At<'a> {
    pub file: &'a str,
    pub table: &'a str,
    pub key: &'a str,
}

impl<'a> At<'a> {
    pub fn err(&self, message: impl Into<String>) -> ConfigError {
        ConfigError {
            file: self.file.to_string(),
            key: if self.table.is_empty() {
                self.key.to_string()
            } else {
                format!("[{}] {}", self.table, self.key)
            },
            message: message.into(),
        }
    }
    /// The table this top-level key names.
    pub fn inside(&self) -> At<'a> {
        At {
            table: self.key,
            ..*self
        }
    }
    /// Another key of the same table (`speed_rpm.count`).
    pub fn key<'b>(&self, key: &'b str) -> At<'b>
    where
        'a: 'b,
    {
        At { key, ..*self }
    }
}

pub fn show(v: &Value) -> String {
    let s = v.to_string();
    if s.len() > 60 {
        format!("{}…", &s[..60])
    } else {
        s
    }
}

pub fn type_name(v: &Value) -> &'static str {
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

pub fn number(at: &At, v: &Value) -> Result<f64, ConfigError> {
    match v {
        Value::Float(x) => Ok(*x),
        Value::Integer(i) => Ok(*i as f64),
        _ => Err(at.err(format!(
            "expected a number, found {} ({})",
            type_name(v),
            show(v)
        ))),
    }
}

/// A physical scalar, checked against its spec.
pub fn checked(at: &At, spec: &ParamSpec, v: &Value) -> Result<f64, ConfigError> {
    let x = number(at, v)?;
    if !spec.check.ok(x) {
        let unit = if spec.unit.is_empty() {
            String::new()
        } else {
            format!(" ({})", spec.unit)
        };
        return Err(at.err(format!(
            "{x} is not allowed: {} must be {}{unit}",
            spec.help,
            spec.check.describe()
        )));
    }
    Ok(x)
}

pub fn integer(at: &At, v: &Value, min: i64) -> Result<u32, ConfigError> {
    match v {
        Value::Integer(i) if *i >= min && *i <= u32::MAX as i64 => Ok(*i as u32),
        Value::Integer(i) => Err(at.err(format!(
            "{i} is not allowed: must be a whole number in [{min}, {}]",
            u32::MAX
        ))),
        _ => Err(at.err(format!(
            "expected a whole number >= {min}, found {} ({})",
            type_name(v),
            show(v)
        ))),
    }
}

pub fn boolean(at: &At, v: &Value) -> Result<bool, ConfigError> {
    v.as_bool()
        .ok_or_else(|| at.err(format!("expected true or false, found {}", type_name(v))))
}

/// One of the allowed words.
pub fn string<'v>(at: &At, v: &'v Value, allowed: &[&str]) -> Result<&'v str, ConfigError> {
    match v {
        Value::String(s) if allowed.contains(&s.as_str()) => Ok(s),
        _ => Err(at.err(format!(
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
        ))),
    }
}

/// One of the allowed words, as what it stands for.
pub fn pick<T: Copy>(at: &At, v: &Value, words: &[(&str, T)]) -> Result<T, ConfigError> {
    let allowed: Vec<&str> = words.iter().map(|w| w.0).collect();
    let s = string(at, v, &allowed)?;
    Ok(words.iter().find(|w| w.0 == s).expect("allowed").1)
}

pub const MODEL_NAMES: [&str; 4] = ["DNF", "DWF", "MNF", "MWF"];

pub fn model(at: &At, v: &Value) -> Result<Model, ConfigError> {
    Ok(Model::parse(string(at, v, &MODEL_NAMES)?).expect("checked above"))
}

/// `[table]` itself, at the top level.
pub fn table<'t>(at: &At, v: &'t Value) -> Result<&'t Table, ConfigError> {
    v.as_table().ok_or_else(|| {
        at.err(format!(
            "expected a table [{}], found {}",
            at.key,
            type_name(v)
        ))
    })
}

pub fn unknown(at: &At, allowed: &[&str]) -> ConfigError {
    at.err(format!(
        "unknown key;{} allowed here: {}",
        did_you_mean(at.key, allowed)
            .map(|s| format!(" did you mean {s}?"))
            .unwrap_or_default(),
        allowed.join(", ")
    ))
}

/// Edits (insertions, deletions, substitutions, case ignored) from a to b.
pub fn edit_distance(a: &str, b: &str) -> usize {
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
pub fn did_you_mean<'a>(word: &str, allowed: &[&'a str]) -> Option<&'a str> {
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
