//! The run manifest: everything needed to know how a CSV was made.

use super::stream::Format;
use crate::config::Config;
use crate::engine::{RunInfo, SubstepGroup};
use crate::gpu::AdapterDesc;
use serde::{Deserialize, Deserializer, Serialize};
use serde_json::{Map, Value, json};

fn toml_to_json(v: &toml::Value) -> Value {
    match v {
        toml::Value::String(s) => json!(s),
        toml::Value::Integer(i) => json!(i),
        toml::Value::Float(f) => json!(f),
        toml::Value::Boolean(b) => json!(b),
        toml::Value::Datetime(d) => json!(d.to_string()),
        toml::Value::Array(a) => Value::Array(a.iter().map(toml_to_json).collect()),
        toml::Value::Table(t) => Value::Object(
            t.iter()
                .map(|(k, v)| (k.clone(), toml_to_json(v)))
                .collect(),
        ),
    }
}

/// How a shard's lanes sit in the whole run (`--shard I/N`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Shard {
    pub index: u64,
    pub count: u64,
    pub first_lane: u64,
    pub lanes: u64,
    pub total_lanes: u64,
}

/// Where a run's wall time went (grid and sweep).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Timings {
    pub open_backend: f64,
    /// integration, with a streamed output's formatting of each block
    pub run: f64,
    pub finish_output: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub build_lanes: Option<f64>,
}

/// A key present with a value or null, told from a key absent (None).
fn present<'de, D: Deserializer<'de>, T: Deserialize<'de>>(
    d: D,
) -> Result<Option<Option<T>>, D::Error> {
    Option::<T>::deserialize(d).map(Some)
}

/// The run manifest (`<output>.manifest.json`), typed: what every command
/// writes, then what grid and sweep add (None: the command does not write
/// the key), then a command's own sections (`census`, `basins`, `trace`,
/// `merged_from`) in `rest`. Written through a JSON object, so its keys
/// come out sorted, as they always have.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub tool: String,
    pub version: String,
    pub command: String,
    pub argv: Vec<String>,
    pub config_file: String,
    pub config_as_written: Value,
    pub resolved: Value,
    pub output: String,
    pub instances: u64,
    pub rows: u64,
    pub backend: String,
    pub adapter: Option<AdapterDesc>,
    pub precision: String,
    pub substeps: Vec<SubstepGroup>,
    pub warnings: Vec<String>,
    pub chunk_samples: Vec<u32>,
    pub capped_steps: u64,
    /// legs accepted with no time (0: none is made; a check a reader can
    /// see)
    #[serde(default)]
    pub zero_time_legs: u64,
    pub wall_time_s: f64,
    pub instance_steps: u64,
    pub instance_steps_per_s: f64,
    pub samples_per_s: f64,
    pub finished_unix_s: u64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub config_hash: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub resumed: Option<bool>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rows_not_ok: Option<u64>,
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "present"
    )]
    pub backend_choice: Option<Option<String>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub format: Option<Format>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub timings_s: Option<Timings>,
    /// Some(None): a whole run (null); absent where the command has no shards
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "present"
    )]
    pub shard: Option<Option<Shard>>,
    #[serde(flatten)]
    pub rest: Map<String, Value>,
}

impl Manifest {
    /// As the file holds it.
    pub fn to_json(&self) -> Value {
        serde_json::to_value(self).expect("a manifest is plain data")
    }

    /// The shard, when this run was one.
    pub fn shard(&self) -> Option<&Shard> {
        self.shard.as_ref().and_then(|s| s.as_ref())
    }
}

pub fn build(
    cfg: &Config,
    command: &str,
    output: &str,
    instances: usize,
    rows: usize,
    info: &RunInfo,
) -> Manifest {
    Manifest {
        tool: "gearlube-gpu".into(),
        version: env!("CARGO_PKG_VERSION").into(),
        command: command.into(),
        argv: std::env::args().collect(),
        config_file: cfg.file.display().to_string(),
        config_as_written: toml_to_json(&toml::Value::Table(cfg.raw.clone())),
        resolved: json!({
            "model": cfg.opt.model.name(),
            "physical": cfg.phys,
            "options": cfg.opt,
            "simulation": cfg.sim,
            "derived": {
                "base_pitch": cfg.phys.derived().base_pitch,
                "equivalent_mass": cfg.phys.derived().m_e,
                "damping": cfg.phys.derived().damping,
                "static_dte": cfg.phys.derived().dte_static,
            },
        }),
        output: output.into(),
        instances: instances as u64,
        rows: rows as u64,
        backend: info.backend.clone(),
        adapter: info.adapter.clone(),
        precision: info.precision.label().into(),
        substeps: info.substeps.clone(),
        warnings: info.warnings.clone(),
        chunk_samples: info.chunk_samples.clone(),
        capped_steps: info.legs.capped_steps,
        zero_time_legs: info.legs.zero_time_legs,
        wall_time_s: info.wall_s,
        instance_steps: info.instance_steps,
        instance_steps_per_s: info.instance_steps_per_s,
        samples_per_s: info.samples_per_s,
        finished_unix_s: std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_secs())
            .unwrap_or(0),
        config_hash: None,
        resumed: None,
        rows_not_ok: None,
        backend_choice: None,
        format: None,
        timings_s: None,
        shard: None,
        rest: Map::new(),
    }
}
