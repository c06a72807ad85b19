//! Instance-steps per second per model on the GPU (a quick look; the
//! benchmark is benches/throughput.rs).
use gearlube_gpu::config::{Precision, Simulation, Substeps};
use gearlube_gpu::engine::{Backend, execute, open_backend};
use gearlube_gpu::model::{Model, Options, Physical};
use gearlube_gpu::schedule::Lane;
fn main() {
    let gpu = open_backend(Backend::Gpu, None, Precision::F32)
        .unwrap()
        .unwrap();
    for m in Model::ALL {
        let l: Vec<Lane> = (0..16384)
            .map(|i| Lane {
                phys: Physical::default(),
                opt: Options {
                    model: m,
                    ..Default::default()
                },
                speeds: vec![1000.0 + 6000.0 * i as f64 / 16384.0],
                direction: None,
            })
            .collect();
        let s = Simulation {
            discard: 1000,
            average: 1000,
            substeps: Substeps::Fixed(1),
            precision: Precision::F32,
            ..Default::default()
        };
        let o = execute(&l, &s, Some(&gpu), &|_, _| {}, &|| false).unwrap();
        let c = execute(&l[..4096], &s, None, &|_, _| {}, &|| false).unwrap();
        let (g, c) = (o.info.instance_steps_per_s, c.info.instance_steps_per_s);
        println!(
            "{m:?}: GPU f32 {g:.3e} steps/s, CPU f64 {c:.3e} steps/s, ratio {:.1}",
            g / c
        );
    }
}
