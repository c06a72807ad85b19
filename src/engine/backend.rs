//! Which backend a run takes: `--backend auto|gpu|cpu`, and auto's
//! choice by the amount of work.

use super::*;
use crate::knobs::Knobs;

/// Opens the GPU for a backend choice: Some(gpu), or None for the CPU path,
/// with the warning to show when `auto` fell back to the CPU.
pub fn open_backend(
    backend: Backend,
    adapter: Option<&str>,
    precision: Precision,
    knobs: &Knobs,
) -> Result<(Option<Gpu>, Option<String>)> {
    let f64 = precision == Precision::F64;
    match backend {
        Backend::Cpu => Ok((None, None)),
        Backend::Gpu => Ok((Some(Gpu::open_with(adapter, f64, knobs)?), None)),
        Backend::Auto => {
            if gpu::context::list().is_empty() {
                // what scripts/test.sh sets under CI=true: a machine that
                // must have an adapter fails rather than falls back
                if knobs.require_gpu {
                    anyhow::bail!(
                        "no GPU adapter found and GEARLUBE_REQUIRE_GPU=1: not falling back to the CPU"
                    );
                }
                Ok((
                    None,
                    Some(
                        "no GPU adapter found; running on the CPU (f64 RK4). Use --backend gpu to require one."
                            .into(),
                    ),
                ))
            } else {
                Ok((Some(Gpu::open_with(adapter, f64, knobs)?), None))
            }
        }
    }
}
/// `--backend auto` with an adapter: the GPU when it would finish first.
/// Each side's time is start-up + instance-steps / rate. The rates are what
/// `gearlube-gpu bench` measured on the development machine for a software
/// adapter (lavapipe on 2 threads: 3e7 f32 and 2e7 f64 instance-steps/s at
/// 131k instances, start-up 0.3 s) and the CPU path (9e6 a thread), per
/// thread for both, since a software adapter runs on the same cores; for a
/// hardware GPU an assumption until `bench` has run on one (1e9 f32, 1e8
/// f64, start-up 0.5 s), each scaled down below the instances that fill the
/// device (4096 software, 65536 hardware) as the square root of the
/// fraction filled (lavapipe, measured: 3.7e6 at 64 instances, 1/8 of its
/// full rate).
/// `require_gpu` (GEARLUBE_REQUIRE_GPU=1) keeps the GPU. Returns the
/// choice and the reason the closing line and the manifest give.
pub fn auto_by_work(
    gpu: Gpu,
    instances: usize,
    steps: u64,
    precision: Precision,
    require_gpu: bool,
) -> (Option<Gpu>, String) {
    if require_gpu {
        return (Some(gpu), "GPU: GEARLUBE_REQUIRE_GPU=1".into());
    }
    let software = gpu.desc.device_type == "Cpu";
    // a software adapter runs on the same cores as the CPU path
    let threads = rayon::current_num_threads() as f64;
    let (rate, start) = match (software, precision) {
        (true, Precision::F32) => (1.5e7 * threads, 0.3),
        (true, Precision::F64) => (1e7 * threads, 0.3),
        (false, Precision::F32) => (1e9, 0.5),
        (false, Precision::F64) => (1e8, 0.5),
    };
    // fewer instances than fill the device run at a fraction of its rate
    let fill = if software { 4096.0 } else { 65536.0 };
    let rate = rate * (instances as f64 / fill).min(1.0).sqrt();
    let cpu_rate = 9e6 * threads;
    let t_gpu = start + steps as f64 / rate;
    let t_cpu = steps as f64 / cpu_rate;
    let why = format!(
        "{steps:.3e} instance-steps: about {t_gpu:.2} s on {} against {t_cpu:.2} s on the CPU",
        gpu.desc.name
    );
    if t_cpu < t_gpu {
        (None, format!("CPU (auto): {why}"))
    } else {
        (Some(gpu), format!("GPU (auto): {why}"))
    }
}
