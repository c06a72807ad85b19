//! What the motion's diagnostics and mesh-locked stepping cost, on the GPU
//! (f32) and the CPU path (f64 RK4, all cores), on the same grid: MWF at
//! η = 0.25 Pa s, speeds spread over 1000–7000 rpm, one substep. For each
//! scheme, without diagnostics, with the default ones (64 section points,
//! orders 0.5, 1, 2, 3) and with the default ones and the Lyapunov shadow; each the fastest of `REPEAT` runs (the machine's
//! speed drifts), the pipelines compiled before the timing.
//!
//! `N=16384 SAMPLES=4000 REPEAT=3 cargo run --release --example dynprobe`
//!
//! `ONLY=mesh-locked/default` (and `BACKEND=gpu` or `cpu`) runs one
//! variant on one side, so that a process-level timer can pair two variants
//! run in turn: on a shared machine the pairing, not the minimum, is what
//! holds a 10% difference.
use gearlube_gpu::config::{Simulation, Substeps};
use gearlube_gpu::engine::execute;
use gearlube_gpu::gpu::Gpu;
use gearlube_gpu::model::{Model, Options, Physical};
use gearlube_gpu::observe::Diagnostics;
use gearlube_gpu::schedule::Lane;
use gearlube_gpu::stepping::Stepping;

fn env(k: &str, d: usize) -> usize {
    std::env::var(k)
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(d)
}

fn main() {
    gearlube_gpu::gpu::context::quiet_loader();
    let gpu = Gpu::open(None, false).expect("a GPU adapter (lavapipe will do)");
    let (n, samples, repeat) = (
        env("N", 16384),
        env("SAMPLES", 4000) as u32,
        env("REPEAT", 3),
    );
    let nc = n.min(4096);
    let lanes: Vec<Lane> = (0..n)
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
        .collect();
    println!(
        "{} ({}), N = {n} (CPU: {nc}), {samples} samples, fastest of {repeat}",
        gpu.desc.name, gpu.desc.backend
    );
    println!(
        "{:>14} {:>12} {:>11} {:>16} {:>11} {:>16}",
        "stepping", "diagnostics", "GPU wall s", "GPU steps/s", "CPU wall s", "CPU steps/s"
    );
    let only = |points: u32, harmonics: Vec<f64>| Diagnostics {
        poincare_points: points,
        harmonics,
        ..Diagnostics::none()
    };
    let pick = std::env::var("ONLY").ok();
    let side = std::env::var("BACKEND").ok();
    let mut variants = vec![];
    for stepping in [Stepping::SampleLocked, Stepping::MeshLocked] {
        for (dname, diag) in [
            ("none", Diagnostics::none()),
            ("section", only(64, vec![])),
            ("orders", only(0, vec![0.5, 1.0, 2.0, 3.0])),
            ("default", Diagnostics::default()),
            (
                "lyapunov",
                Diagnostics {
                    lyapunov: true,
                    ..Diagnostics::default()
                },
            ),
        ] {
            let sim = Simulation {
                discard: samples / 2,
                average: samples / 2,
                substeps: Substeps::Fixed(1),
                stepping,
                diag,
                ..Default::default()
            };
            if pick
                .as_deref()
                .is_some_and(|p| p != format!("{}/{dname}", stepping.name()))
            {
                continue;
            }
            let warm = Simulation {
                discard: 4,
                average: 4,
                ..sim.clone()
            };
            execute(&lanes[..64], &warm, Some(&gpu), &|_, _| {}, &|| false).unwrap();
            variants.push((stepping, dname, sim, [(f64::INFINITY, 0.0); 2]));
        }
    }
    // rounds over all variants, so that the machine's drift falls on each
    for _ in 0..repeat {
        for (_, _, sim, best) in variants.iter_mut() {
            for (k, cpu) in [false, true].into_iter().enumerate() {
                if side.as_deref().is_some_and(|b| b != ["gpu", "cpu"][k]) {
                    continue;
                }
                let o = if cpu {
                    execute(&lanes[..nc], sim, None, &|_, _| {}, &|| false)
                } else {
                    execute(&lanes, sim, Some(&gpu), &|_, _| {}, &|| false)
                }
                .unwrap();
                if o.info.wall_s < best[k].0 {
                    best[k] = (o.info.wall_s, o.info.instance_steps_per_s);
                }
            }
        }
    }
    let base = variants[0].3;
    for (stepping, dname, _, [g, c]) in &variants {
        println!(
            "{:>14} {dname:>12} {:>11.3} {:>16.3e} {:>11.3} {:>16.3e}   ({:.2}x, {:.2}x the first row)",
            stepping.name(),
            g.0,
            g.1,
            c.0,
            c.1,
            g.0 / base[0].0,
            c.0 / base[1].0
        );
    }
}
