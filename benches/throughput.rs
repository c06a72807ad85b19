//! Instance-steps per second of the GPU path and the CPU RK4 path in the same
//! run, for the reference model (MWF, η = 0.25 Pa s, speeds spread over
//! 1000–7000 rpm), N = 1k, 16k, 128k instances. `cargo bench` prints a table.
//!
//! An instance-step is one RK4 step of one instance (4 right-hand sides).
//! The CPU path is what `--backend cpu` runs: f64 RK4 on all cores (rayon).
//! It is timed on min(N, 4096) instances: its cost per step does not depend
//! on N, and 128k instances would take minutes.

use gearlube_gpu::config::{Precision, Simulation, Substeps};
use gearlube_gpu::engine::{Backend, execute, open_backend};
use gearlube_gpu::model::{Model, Options, Physical};
use gearlube_gpu::schedule::Lane;

fn lanes(n: usize) -> Vec<Lane> {
    (0..n)
        .map(|i| Lane {
            phys: Physical::default(),
            opt: Options {
                model: Model::MWF,
                ..Default::default()
            },
            speeds: vec![1000.0 + 6000.0 * i as f64 / n as f64],
            direction: None,
            ..Default::default()
        })
        .collect()
}

fn sim(samples: u32, precision: Precision) -> Simulation {
    Simulation {
        discard: samples / 2,
        average: samples / 2,
        substeps: Substeps::Fixed(1),
        precision,
        ..Default::default()
    }
}

fn main() {
    gearlube_gpu::gpu::context::quiet_loader();
    let gpu = open_backend(Backend::Gpu, None, Precision::F32)
        .expect("a GPU adapter (lavapipe will do)")
        .expect("gpu");
    let gpu64 = open_backend(Backend::Gpu, None, Precision::F64)
        .ok()
        .flatten();
    println!(
        "GPU: {} ({}), CPU: {} threads",
        gpu.desc.name,
        gpu.desc.backend,
        rayon::current_num_threads()
    );
    // compile each kernel once before timing anything: `execute` builds its
    // kernel per call, and Mesa keeps compiled shaders in its disk cache, so
    // the timed calls pay a cache hit (~0.2 s on lavapipe here) instead of a
    // compile (~0.6 s, measured with MESA_SHADER_CACHE_DISABLE=true)
    let warm = lanes(64);
    execute(
        &warm,
        &sim(8, Precision::F32),
        Some(&gpu),
        &|_, _| {},
        &|| false,
    )
    .unwrap();
    if let Some(g) = &gpu64 {
        execute(&warm, &sim(8, Precision::F64), Some(g), &|_, _| {}, &|| {
            false
        })
        .unwrap();
    }
    println!(
        "{:>8} {:>9} {:>16} {:>16} {:>16} {:>8}",
        "N", "samples", "GPU f32 steps/s", "GPU f64 steps/s", "CPU f64 steps/s", "GPU/CPU"
    );
    for (n, samples) in [(1024usize, 20000u32), (16384, 2000), (131072, 400)] {
        let l = lanes(n);
        let g32 = execute(
            &l,
            &sim(samples, Precision::F32),
            Some(&gpu),
            &|_, _| {},
            &|| false,
        )
        .unwrap();
        let g64 = gpu64.as_ref().map(|g| {
            execute(
                &l,
                &sim(samples, Precision::F64),
                Some(g),
                &|_, _| {},
                &|| false,
            )
            .unwrap()
        });
        let nc = n.min(4096);
        let c = execute(
            &l[..nc],
            &sim(samples, Precision::F64),
            None,
            &|_, _| {},
            &|| false,
        )
        .unwrap();
        let (a, b) = (g32.info.instance_steps_per_s, c.info.instance_steps_per_s);
        println!(
            "{n:>8} {samples:>9} {a:>16.3e} {:>16} {b:>16.3e} {:>7.1}x",
            g64.map(|o| format!("{:.3e}", o.info.instance_steps_per_s))
                .unwrap_or_else(|| "n/a".into()),
            a / b
        );
    }
}
