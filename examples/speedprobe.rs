//! Instance-steps per second per model on the GPU against the CPU path in the
//! same run (a quick look; the benchmark is benches/throughput.rs).
//!
//! `MODELS=MNF,MWF` picks models, `SAMPLES=8000` the samples per instance
//! (half discarded); each GPU run is preceded by a short one that compiles
//! its pipeline into Mesa's shader cache, so the timed run pays a cache hit,
//! not a compile. `GPU_ONLY=1` skips
//! the CPU run.
use gearlube_gpu::config::{Precision, Simulation, Substeps};
use gearlube_gpu::engine::execute;
use gearlube_gpu::gpu::Gpu;
use gearlube_gpu::model::{Model, Options, Physical};
use gearlube_gpu::schedule::Lane;
fn main() {
    gearlube_gpu::gpu::context::quiet_loader();
    let gpu = Gpu::open(None, false).unwrap();
    let samples: u32 = std::env::var("SAMPLES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(4000);
    let only = std::env::var("MODELS").unwrap_or_default();
    for m in Model::ALL {
        if !only.is_empty() && !only.contains(&format!("{m:?}")) {
            continue;
        }
        let l: Vec<Lane> = (0..16384)
            .map(|i| Lane {
                phys: Physical::default(),
                opt: Options {
                    model: m,
                    ..Default::default()
                },
                speeds: vec![1000.0 + 6000.0 * i as f64 / 16384.0],
                direction: None,
                ..Default::default()
            })
            .collect();
        let s = Simulation {
            discard: samples / 2,
            average: samples / 2,
            substeps: Substeps::Fixed(1),
            precision: Precision::F32,
            ..Default::default()
        };
        let warm = Simulation {
            discard: 4,
            average: 4,
            ..s.clone()
        };
        execute(&l, &warm, Some(&gpu), &|_, _| {}, &|| false).unwrap();
        let o = execute(&l, &s, Some(&gpu), &|_, _| {}, &|| false).unwrap();
        if std::env::var("GPU_ONLY").is_ok() {
            println!("{m:?}: GPU f32 {:.3e} steps/s", o.info.instance_steps_per_s);
            continue;
        }
        let c = execute(&l[..4096], &s, None, &|_, _| {}, &|| false).unwrap();
        let (g, c) = (o.info.instance_steps_per_s, c.info.instance_steps_per_s);
        println!(
            "{m:?}: GPU f32 {g:.3e} steps/s, CPU f64 {c:.3e} steps/s, ratio {:.1}",
            g / c
        );
    }
}
