//! The run manifest: everything needed to know how a CSV was made.

use crate::config::Config;
use crate::engine::RunInfo;
use serde_json::{Value, json};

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

pub fn build(
    cfg: &Config,
    command: &str,
    output: &str,
    instances: usize,
    rows: usize,
    info: &RunInfo,
) -> Value {
    json!({
        "tool": "gearlube-gpu",
        "version": env!("CARGO_PKG_VERSION"),
        "command": command,
        "argv": std::env::args().collect::<Vec<_>>(),
        "config_file": cfg.file.display().to_string(),
        "config_as_written": toml_to_json(&toml::Value::Table(cfg.raw.clone())),
        "resolved": {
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
        },
        "output": output,
        "instances": instances,
        "rows": rows,
        "backend": info.backend,
        "adapter": info.adapter,
        "precision": info.precision,
        "substeps": info.substeps,
        "warnings": info.warnings,
        "chunk_samples": info.chunk_samples,
        "capped_steps": info.capped_steps,
        "wall_time_s": info.wall_s,
        "instance_steps": info.instance_steps,
        "instance_steps_per_s": info.instance_steps_per_s,
        "samples_per_s": info.samples_per_s,
        "finished_unix_s": std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0),
    })
}
