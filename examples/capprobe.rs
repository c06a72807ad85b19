//! Bisects the largest chunk (samples per dispatch) that lavapipe completes,
//! which measures how its loop cap counts the kernel's loops; the numbers
//! behind `gpu::shader::loop_iterations_per_sample`. Run with
//! `GEARLUBE_UNSAFE_CHUNK=1 cargo run --release --example capprobe`.
use gearlube_gpu::gpu::*;
use gearlube_gpu::model::*;
fn works(gpu: &Gpu, k: &Kernel<f32>, ns: u32, fourier: bool, chunk: u32) -> bool {
    let phys = Physical {
        viscosity: 0.25,
        ..Default::default()
    };
    let opt = Options {
        model: Model::MWF,
        profile: if fourier {
            ContactProfile::Fourier30
        } else {
            ContactProfile::Exact
        },
        ..Default::default()
    };
    let p: Params<f32> = Params::new(&phys, &opt);
    let s = [Speed::<f32>::new(3011.0, 50.0, 1e-5, ns)];
    let st = [(0.0f32, 0.0f32, 0u32)];
    // total samples = 2 chunks exactly
    let r = run_batch(
        gpu,
        k,
        &Batch {
            params: &[p],
            speeds: &s,
            rows: 1,
            discard: chunk,
            average: chunk,
            substeps: ns,
            chunk,
            start: &st,
        },
        &mut |_| {},
        &|| false,
    );
    match r {
        Ok(m) => m[0].status == 1,
        Err(_) => false,
    }
}
fn main() {
    let gpu = Gpu::open(None, false).unwrap();
    let k = Kernel::<f32>::new(&gpu).unwrap();
    for (ns, fourier) in [(1u32, false), (2, false), (5, false), (1, true), (2, true)] {
        let (mut lo, mut hi) = (1u32, 70000u32);
        while hi - lo > 1 {
            let m = (lo + hi) / 2;
            if works(&gpu, &k, ns, fourier, m) {
                lo = m
            } else {
                hi = m
            }
        }
        println!(
            "ns={ns} fourier={fourier}: max working chunk {lo}, formula {}  -> iterations/sample at cap {:.3}",
            shader::max_chunk(ns, fourier, 2 * lo),
            65535.0 / lo as f64
        );
    }
}
