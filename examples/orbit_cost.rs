//! What refining the periodic orbits costs (issue: "a grid of 4096 periodic
//! rows refines in at most the time of one more averaging window"): the
//! same lanes run three times on one backend in one process, the kernels
//! best of three each, interleaved, by the runs' own wall time (the
//! kernels' compile left out; a warm-up run first):
//!
//! - the config's window without `[diagnostics] orbits`;
//! - the same with the orbits refined (`orbit::refine_rows` as the block's
//!   pass, as `grid` runs it);
//! - without orbits, the averaging window twice as long.
//!
//! The refinement's cost is the second minus the first; one more averaging
//! window is the third minus the first.
//!
//!     cargo run --release --example orbit_cost -- configs/orbits_map.toml [gpu|cpu]

use gearlube_gpu::config::{Simulation, load};
use gearlube_gpu::engine::execute_posted;
use gearlube_gpu::gpu::Gpu;

fn run(
    lanes: &[gearlube_gpu::schedule::Lane],
    sim: &Simulation,
    gpu: Option<&Gpu>,
    orbits: bool,
) -> (f64, usize) {
    let sim = Simulation {
        diag: gearlube_gpu::observe::Diagnostics {
            orbits,
            ..sim.diag.clone()
        },
        ..sim.clone()
    };
    let out = execute_posted(
        lanes,
        &sim,
        gpu,
        &|_, _| {},
        &|| false,
        &|_| {},
        gearlube_gpu::orbit::post_for(&sim),
    )
    .expect("run");
    let refined = out
        .rows
        .iter()
        .flatten()
        .filter(|r| r.diag.orbit.is_some_and(|o| o.converged))
        .count();
    // the run's own wall time: from the compiled pipelines to the last
    // row, the refinement included (`RunInfo::wall_s`)
    (out.info.wall_s, refined)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let path = args
        .get(1)
        .map(String::as_str)
        .unwrap_or("configs/orbits_map.toml");
    let on_gpu = args.get(2).map(String::as_str) != Some("cpu");
    let cfg = load(std::path::Path::new(path)).expect("config");
    let lanes = gearlube_gpu::schedule::grid_lanes(&cfg).expect("lanes");
    let gpu = on_gpu.then(|| {
        Gpu::open(
            None,
            cfg.sim.precision == gearlube_gpu::config::Precision::F64,
        )
        .expect("a GPU adapter")
    });
    let g = gpu.as_ref();
    let sim = cfg.sim.clone();
    let twice = Simulation {
        average: 2 * sim.average,
        ..sim.clone()
    };
    // warm-up: pipelines, caches
    run(&lanes[..lanes.len().min(64)], &sim, g, true);
    // the best of three of each, interleaved (this machine's run-to-run
    // spread is larger than the differences)
    let (mut base, mut with, mut longer, mut refined) = (f64::MAX, f64::MAX, f64::MAX, 0);
    for _ in 0..3 {
        base = base.min(run(&lanes, &sim, g, false).0);
        let (w, r) = run(&lanes, &sim, g, true);
        (with, refined) = (with.min(w), r);
        longer = longer.min(run(&lanes, &twice, g, false).0);
    }
    println!(
        "{} rows on {}: window {} + {} samples {base:.2} s; with the orbits refined ({refined} converged) {with:.2} s (+{:.2} s); with average {} {longer:.2} s (+{:.2} s): the refinement costs {:.2} of one more averaging window",
        lanes.len(),
        g.map(|g| g.desc.name.as_str()).unwrap_or("the CPU path"),
        sim.discard,
        sim.average,
        with - base,
        twice.average,
        longer - base,
        (with - base) / (longer - base)
    );
}
