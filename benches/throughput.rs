//! `cargo bench --bench throughput`: the table of `gearlube-gpu bench` at
//! its defaults (DNF and MWF, 16k and 131k instances, 2000 samples, GPU f32
//! and f64 against the CPU path in the same run), from the same code
//! (`gearlube_gpu::bench`), so the README's table, the command and the
//! benchmark cannot disagree. `BENCH_INSTANCES=1024,4096` and
//! `BENCH_SAMPLES=400` change the sizes.

fn main() {
    gearlube_gpu::gpu::context::quiet_loader();
    let mut spec = gearlube_gpu::bench::Spec {
        knobs: gearlube_gpu::knobs::Knobs::from_env(),
        ..Default::default()
    };
    if let Ok(n) = std::env::var("BENCH_INSTANCES") {
        spec.instances = n.split(',').filter_map(|x| x.trim().parse().ok()).collect();
    }
    if let Some(s) = std::env::var("BENCH_SAMPLES")
        .ok()
        .and_then(|s| s.parse().ok())
    {
        spec.samples = s;
    }
    let report = gearlube_gpu::bench::run(
        &spec,
        &gearlube_gpu::bench::Hooks {
            progress: &|e| {
                eprintln!(
                    "{} N={} {} {}: {:.3e} instance-steps/s",
                    e.model, e.instances, e.backend, e.precision, e.steps_per_s
                )
            },
            stop: &|| false,
            warn: &|w| eprintln!("warning: {w}"),
        },
    )
    .expect("the benchmark runs");
    print!("{}", gearlube_gpu::bench::table(&report));
}
