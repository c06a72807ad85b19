#![allow(clippy::all)]
use gearlube_gpu::gpu::*;
use gearlube_gpu::model::*;
use gearlube_gpu::solver::rk4::Rk4;
use gearlube_gpu::solver::*;
fn main() {
    let gpu = Gpu::open(None, true).unwrap();
    println!("{:?}", gpu.desc);
    let d: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string("tests/data/reference_points.json").unwrap())
            .unwrap();
    let pts = d["points"].as_array().unwrap();
    for ns in [1u32, 10] {
        let sel: Vec<&serde_json::Value> = pts
            .iter()
            .filter(|p| p["substeps"].as_u64().unwrap() as u32 == ns)
            .collect();
        for f64mode in [false, true] {
            let t = std::time::Instant::now();
            let mut params64 = vec![];
            let mut speeds64 = vec![];
            for (i, pt) in sel.iter().enumerate() {
                let mut phys = Physical::default();
                phys.viscosity = pt["viscosity"].as_f64().unwrap();
                let opt = Options {
                    model: Model::parse(pt["model"].as_str().unwrap()).unwrap(),
                    profile: if pt["contact_profile"] == "exact" {
                        ContactProfile::Exact
                    } else {
                        ContactProfile::Fourier30
                    },
                    ..Default::default()
                };
                let mut p: Params<f64> = Params::new(&phys, &opt);
                p.speed_first = i as u32;
                p.out_first = i as u32;
                p.speed_count = 1;
                params64.push(p);
                speeds64.push(Speed::<f64>::new(
                    pt["speed_rpm"].as_f64().unwrap(),
                    50.0,
                    1e-5,
                    ns,
                ));
            }
            let fourier = true;
            let chunk = shader::max_chunk(ns, fourier, 120000);
            let res: Vec<Metrics<f64>> = if f64mode {
                let k = Kernel::<f64>::new(&gpu).unwrap();
                let start = vec![(0.0, 0.0, 0u32); sel.len()];
                run_batch(
                    &gpu,
                    &k,
                    &Batch {
                        params: &params64,
                        speeds: &speeds64,
                        rows: sel.len(),
                        discard: 100000,
                        average: 20000,
                        substeps: ns,
                        chunk,
                        start: &start,
                    },
                    &mut |_| {},
                    &|| false,
                )
                .unwrap()
            } else {
                let k = Kernel::<f32>::new(&gpu).unwrap();
                let p32: Vec<Params<f32>> = sel
                    .iter()
                    .enumerate()
                    .map(|(i, pt)| {
                        let mut phys = Physical::default();
                        phys.viscosity = pt["viscosity"].as_f64().unwrap();
                        let opt = Options {
                            model: Model::parse(pt["model"].as_str().unwrap()).unwrap(),
                            profile: if pt["contact_profile"] == "exact" {
                                ContactProfile::Exact
                            } else {
                                ContactProfile::Fourier30
                            },
                            ..Default::default()
                        };
                        let mut p: Params<f32> = Params::new(&phys, &opt);
                        p.speed_first = i as u32;
                        p.out_first = i as u32;
                        p
                    })
                    .collect();
                let s32: Vec<Speed<f32>> = sel
                    .iter()
                    .map(|pt| Speed::new(pt["speed_rpm"].as_f64().unwrap(), 50.0, 1e-5, ns))
                    .collect();
                let start = vec![(0.0f32, 0.0f32, 0u32); sel.len()];
                run_batch(
                    &gpu,
                    &k,
                    &Batch {
                        params: &p32,
                        speeds: &s32,
                        rows: sel.len(),
                        discard: 100000,
                        average: 20000,
                        substeps: ns,
                        chunk,
                        start: &start,
                    },
                    &mut |_| {},
                    &|| false,
                )
                .unwrap()
                .into_iter()
                .map(|m| Metrics {
                    rdte: m.rdte as f64,
                    odte: m.odte as f64,
                    ..Default::default()
                })
                .collect()
            };
            println!(
                "ns={ns} f64={f64mode} gpu time {:.2}s",
                t.elapsed().as_secs_f64()
            );
            let mut worst = (0.0f64, 0.0f64);
            for (i, m) in res.iter().enumerate() {
                let (cm, _) = run_lane(
                    &params64[i],
                    &speeds64[i..i + 1],
                    Window {
                        discard: 100000,
                        average: 20000,
                    },
                    &mut Rk4 {
                        dt: 1e-5,
                        substeps: ns,
                    },
                    Start::default(),
                    |_| {},
                );
                let rr = (m.rdte / cm[0].rdte - 1.0).abs();
                let ro = (m.odte / cm[0].odte - 1.0).abs();
                worst.0 = worst.0.max(rr);
                worst.1 = worst.1.max(ro);
            }
            println!("  worst rdte {:.2e} odte {:.2e}", worst.0, worst.1);
        }
    }
}
