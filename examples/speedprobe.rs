#![allow(clippy::all)]
use gearlube_gpu::config::{Precision, Simulation, Substeps};
use gearlube_gpu::engine::{Backend, execute, open_backend};
use gearlube_gpu::model::{Model, Options, Physical};
use gearlube_gpu::schedule::Lane;
fn main() {
    let gpu = open_backend(Backend::Gpu, None, Precision::F32)
        .unwrap()
        .unwrap();
    let t = std::time::Instant::now();
    let _k = gearlube_gpu::gpu::Kernel::<f32>::new(&gpu).unwrap();
    println!("compile {:.2}s", t.elapsed().as_secs_f64());
    for (m, spread) in [
        (Model::DNF, false),
        (Model::DNF, true),
        (Model::MWF, false),
        (Model::MWF, true),
    ] {
        let l: Vec<Lane> = (0..16384)
            .map(|i| Lane {
                phys: Physical::default(),
                opt: Options {
                    model: m,
                    ..Default::default()
                },
                speeds: vec![if spread {
                    1000.0 + 6000.0 * i as f64 / 16384.0
                } else {
                    1217.0
                }],
                direction: None,
            })
            .collect();
        let s = Simulation {
            discard: 5000,
            average: 5000,
            substeps: Substeps::Fixed(1),
            precision: Precision::F32,
            ..Default::default()
        };
        let o = execute(&l, &s, Some(&gpu), &|_, _| {}, &|| false).unwrap();
        println!(
            "{:?} spread={spread}: {:.3e} steps/s",
            m, o.info.instance_steps_per_s
        );
    }
}
