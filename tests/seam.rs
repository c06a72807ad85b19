//! `engine::integrate`, the seam under the commands: the end state of every
//! task is read back on both backends (the GPU's state buffer, the CPU
//! twin's lane), and a task started from it goes on where the first one
//! stopped, bit for bit:
//!
//! - sample-locked, a window in two tasks (the second from the first's end
//!   state and clock) equals one task of the whole window: the points (the
//!   moments, the section, the orders, the Lyapunov sum) and the end state;
//! - both steppings, a lane of two speeds (a sweep) equals a task at the
//!   first speed and one at the second from its end with the clock's
//!   fraction cleared, as a sweep clears it at a speed change.
//!
//! Equality is exact because nothing differs between the two runs but where
//! the state was held in between; any tolerance would hide a wrong lane's
//! or a half-restored state. The points are impacting ones (2700 rpm and
//! 4011 rpm part the flanks at 0.25 Pa s) and each has two starts, so a
//! state handed to the wrong lane changes the numbers.

mod common;

use common::open_gpu;
use gearlube_gpu::config::{Config, Simulation, parse_str};
use gearlube_gpu::engine::{Integrated, Kernels, TaskOut, integrate};
use gearlube_gpu::gpu::Gpu;
use gearlube_gpu::schedule::{Lane, grid_lanes};
use std::sync::OnceLock;

fn gpu() -> &'static Gpu {
    static G: OnceLock<Gpu> = OnceLock::new();
    G.get_or_init(|| open_gpu(true))
}

const SCHEMES: [(&str, &str); 4] = [
    ("sample-locked", "stepped"),
    ("sample-locked", "located"),
    ("mesh-locked", "stepped"),
    ("mesh-locked", "located"),
];

fn config(stepping: &str, events: &str, precision: &str) -> Config {
    parse_str(
        &format!(
            "model = \"MWF\"\n[lubricant]\nviscosity = 0.25\n\
             [simulation]\nsubsteps = 4\nstepping = \"{stepping}\"\ncontact_events = \"{events}\"\nprecision = \"{precision}\"\n\
             [diagnostics]\nlyapunov = true\nobservers = [\"rate\"]\n\
             [starts]\ncount = 2\n\
             [grid]\nspeed_rpm = [1500.0, 2700.0, 4011.0]\n"
        ),
        "seam.toml",
    )
    .expect("config")
}

fn window(sim: &Simulation, discard: u32, average: u32) -> Simulation {
    Simulation {
        discard,
        average,
        ..sim.clone()
    }
}

fn run(lanes: &[Lane], sim: &Simulation, k: Option<&Kernels>) -> Vec<TaskOut> {
    let g = k.map(|k| (gpu(), k));
    let Integrated { tasks, .. } =
        integrate(lanes, sim, g, &|_, _| {}, &|| false).expect("integrate");
    assert_eq!(tasks.len(), lanes.len());
    tasks
}

/// The lanes started from the tasks' end states.
fn from_ends(lanes: &[Lane], out: &[TaskOut], clear_frac: bool) -> Vec<Lane> {
    lanes
        .iter()
        .zip(out)
        .map(|(l, t)| {
            let mut init = t.end.expect("the lane did not diverge");
            if clear_frac {
                init.frac = 0;
            }
            Lane { init, ..l.clone() }
        })
        .collect()
}

fn two_tasks_are_one(precision: &str, gpu_path: bool) {
    for (stepping, events) in SCHEMES {
        let cfg = config(stepping, events, precision);
        let kernels = gpu_path.then(|| Kernels::new(gpu(), cfg.sim.precision).expect("kernels"));
        let lanes = grid_lanes(&cfg).expect("lanes");
        assert_eq!(lanes.len(), 6);
        let what = format!("{stepping}, {events}, {precision}, gpu {gpu_path}");

        // every lane ends somewhere of its own, not where it started
        let first = run(&lanes, &window(&cfg.sim, 300, 200), kernels.as_ref());
        for (l, t) in lanes.iter().zip(&first) {
            let end = t.end.expect("no divergence");
            assert_ne!((end.e, end.v), (l.init.e, l.init.v), "{what}");
        }
        for i in 1..first.len() {
            assert_ne!(
                first[i].end,
                first[i - 1].end,
                "{what}: lanes {i} and {}",
                i - 1
            );
        }

        if stepping == "sample-locked" {
            // the window 300 + 200 | 250 + 400 in two tasks, 750 + 400 in one
            let second = run(
                &from_ends(&lanes, &first, false),
                &window(&cfg.sim, 250, 400),
                kernels.as_ref(),
            );
            let whole = run(&lanes, &window(&cfg.sim, 750, 400), kernels.as_ref());
            for (i, (a, b)) in second.iter().zip(&whole).enumerate() {
                assert_eq!(a, b, "{what}: lane {i}, two tasks against one");
                assert!(a.points[0].lyap.is_some() && !a.points[0].sections.is_empty());
            }
        }

        // a sweep's two speeds in one lane, and in two tasks
        let sim = window(&cfg.sim, 300, 200);
        let pair: Vec<Lane> = lanes
            .iter()
            .map(|l| Lane {
                speeds: vec![l.speeds[0], l.speeds[0] * 1.37],
                ..l.clone()
            })
            .collect();
        let swept = run(&pair, &sim, kernels.as_ref());
        let at_second: Vec<Lane> = from_ends(&lanes, &first, true)
            .into_iter()
            .map(|l| Lane {
                speeds: vec![l.speeds[0] * 1.37],
                ..l
            })
            .collect();
        let stepwise = run(&at_second, &sim, kernels.as_ref());
        for (i, (a, b)) in swept.iter().zip(&stepwise).enumerate() {
            assert_eq!(
                a.points[0], first[i].points[0],
                "{what}: lane {i}, first speed"
            );
            assert_eq!(a.points[1], b.points[0], "{what}: lane {i}, second speed");
            assert_eq!(a.end, b.end, "{what}: lane {i}, end");
        }
    }
}

#[test]
fn cpu_two_tasks_are_one() {
    two_tasks_are_one("f32", false);
}

#[test]
fn gpu_f32_two_tasks_are_one() {
    two_tasks_are_one("f32", true);
}

#[test]
fn gpu_f64_two_tasks_are_one() {
    two_tasks_are_one("f64", true);
}

/// A diverged task hands back no end state, on both backends (what it
/// stopped at is not a state to go on from).
#[test]
fn a_diverged_task_has_no_end() {
    let mut cfg = config("mesh-locked", "located", "f32");
    let mut lanes = grid_lanes(&cfg).expect("lanes");
    lanes.truncate(2);
    // a start far outside the sane box diverges at the first sample
    lanes[1].init.v = 1e9;
    cfg.sim = window(&cfg.sim, 20, 20);
    let kernels = Kernels::new(gpu(), cfg.sim.precision).expect("kernels");
    for k in [None, Some(&kernels)] {
        let out = run(&lanes, &cfg.sim, k);
        assert!(out[0].end.is_some(), "gpu {}", k.is_some());
        assert_eq!(out[1].end, None, "gpu {}", k.is_some());
    }
}
