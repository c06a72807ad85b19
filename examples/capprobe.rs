//! Bisects the largest chunk (samples per dispatch) that lavapipe completes,
//! which measures how its loop cap counts the kernel's loops; the numbers
//! behind `gpu::shader::loop_iterations_per_sample`, for both steppings. Run
//! with `GEARLUBE_UNSAFE_CHUNK=1 cargo run --release --example capprobe`.
use gearlube_gpu::config::Simulation;
use gearlube_gpu::engine::{layout, loop_shape};
use gearlube_gpu::gpu::*;
use gearlube_gpu::model::*;
use gearlube_gpu::schedule::Lane;
use gearlube_gpu::stepping::{ContactEvents, Stepping};

fn lane(fourier: bool, rpm: f64) -> Lane {
    Lane {
        phys: Physical {
            viscosity: 0.25,
            ..Default::default()
        },
        opt: Options {
            model: Model::MWF,
            profile: if fourier {
                ContactProfile::Fourier30
            } else {
                ContactProfile::Exact
            },
            ..Default::default()
        },
        speeds: vec![rpm],
        direction: None,
        ..Default::default()
    }
}

fn works(gpu: &Gpu, k: &Kernel<f32>, l: &Lane, sim: &Simulation, ns: u32, chunk: u32) -> bool {
    let (params, speeds, rows) = layout::<f32>(&[l], ns, sim);
    let st = [gearlube_gpu::solver::Start::<f32>::default()];
    // total samples = 2 chunks exactly
    let r = run_batch(
        gpu,
        k,
        &Batch {
            params: &params,
            speeds: &speeds,
            rows,
            discard: chunk,
            average: chunk,
            substeps: ns,
            chunk,
            shape: loop_shape(l, sim, ns),
            start: &st,
            ends: false,
            stepping: sim.stepping,
            events: sim.contact_events,
            points: sim.diag.poincare_points,
            orders: &sim.diag.orders_m(),
            lyapunov: None,
            plugins: 0,
        },
        &mut |_| {},
        &|| false,
    );
    match r {
        Ok(m) => m.metrics[0].status == 1,
        Err(_) => false,
    }
}

fn main() {
    gearlube_gpu::gpu::context::quiet_loader();
    // the point of this probe: chunks past the budget (GEARLUBE_UNSAFE_CHUNK)
    let gpu = Gpu::open_with(None, false, &gearlube_gpu::knobs::Knobs::from_env()).unwrap();
    let k = Kernel::<f32>::new(&gpu).unwrap();
    for stepping in [Stepping::SampleLocked, Stepping::MeshLocked] {
        // 6000 rpm: f_m dt = 0.05, the most cuts per sample of these
        for (ns, fourier, rpm) in [
            (1u32, false, 3011.0),
            (2, false, 3011.0),
            (5, false, 3011.0),
            (1, true, 3011.0),
            (1, true, 6000.0),
        ] {
            // contact events stepped: where nothing crosses (this lane stays
            // in contact), the located scheme takes the same iterations, and
            // the runner budgets the worst case of its legs instead
            let sim = Simulation {
                stepping,
                contact_events: ContactEvents::Stepped,
                ..Default::default()
            };
            let l = lane(fourier, rpm);
            let (mut lo, mut hi) = (1u32, 70000u32);
            while hi - lo > 1 {
                let m = (lo + hi) / 2;
                if works(&gpu, &k, &l, &sim, ns, m) {
                    lo = m
                } else {
                    hi = m
                }
            }
            let shape = loop_shape(&l, &sim, ns);
            println!(
                "{stepping:?} ns={ns} fourier={fourier} {rpm} rpm: max working chunk {lo}, runner allows {} ({shape:?}) -> iterations/sample at cap {:.3}, runner counts {}",
                shader::max_chunk(shape, 2 * lo),
                65535.0 / lo as f64,
                shader::loop_iterations_per_sample(shape)
            );
        }
    }
}
