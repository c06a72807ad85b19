//! `gearlube-gpu check`: a sample of the grid on the GPU and on the adaptive
//! f64 RK45, side by side, with stated tolerances.

use crate::cli::Failure;
use crate::config;
use crate::engine::{self, Backend, Status};
use crate::model::{Params, Speed};
use crate::solver::rk45::{DEFAULT_RTOL, Rk45};
use crate::solver::{Metrics, Start, Window, run_lane};
use rayon::prelude::*;
use std::path::Path;

/// (name, tolerance, getter). RDTE and ODTE: MODEL.md §8 measured RK4 at
/// dt = 1e-5 within 1e-5 (RDTE) and 0.05–0.3% (ODTE) of an accurate solver on
/// periodic points; f32 adds ~1e-7. The others follow the same waveform:
/// the mean like RDTE; std like ODTE's first-order error. Min and max are
/// single sampled values of a waveform with jumps in its curvature, measured
/// up to 1.5e-3 relative (3e-7 m) at 5981 rpm: also ODTE's tolerance.
pub const TOLERANCES: [(&str, f64); 6] = [
    ("rdte", 2e-5),
    ("odte", 5e-3),
    ("dte_mean", 2e-5),
    ("dte_std", 5e-3),
    ("dte_min", 5e-3),
    ("dte_max", 5e-3),
];

/// A metric of the table above by name.
fn get(m: &Metrics<f64>, name: &str) -> f64 {
    m.get(name).expect("a metric name")
}

pub fn run(path: &Path, samples: usize, adapter: Option<&str>) -> Result<(), Failure> {
    let cfg = config::load(path)?;
    let all = crate::schedule::grid_lanes(&cfg)?;
    let n = samples.clamp(1, all.len());
    let lanes: Vec<_> = (0..n).map(|i| all[i * all.len() / n].clone()).collect();
    let args = crate::cli::BackendArgs {
        backend: Backend::Gpu,
        adapter: adapter.map(String::from),
    };
    let gpu = crate::cli::open_backend_for(&cfg, &args)?.expect("gpu backend");
    let out = engine::execute(&lanes, &cfg.sim, Some(&gpu), &|_, _| {}, &|| false)?;
    let reference: Vec<Metrics<f64>> = lanes
        .par_iter()
        .map(|lane| {
            let p: Params<f64> = Params::new(&lane.phys, &lane.opt);
            let sp = [Speed::new(
                lane.speeds[0],
                lane.phys.teeth_pinion,
                cfg.sim.dt,
                1,
            )];
            let mut st = Rk45::new(&p, cfg.sim.dt, DEFAULT_RTOL);
            let (m, _) = run_lane(
                &p,
                &sp,
                Window {
                    discard: cfg.sim.discard,
                    average: cfg.sim.average,
                },
                &mut st,
                Start::default(),
                |_| {},
            );
            m[0]
        })
        .collect();
    println!(
        "GPU ({}, {}) against CPU RK45 f64 (rtol {DEFAULT_RTOL:e}); relative differences:",
        gpu.desc.name, out.info.precision
    );
    print!("{:>6} {:>9} {:>10}", "model", "rpm", "viscosity");
    for (name, _) in TOLERANCES {
        print!(" {name:>10}");
    }
    println!();
    let mut worst = vec![0.0f64; TOLERANCES.len()];
    for (i, lane) in lanes.iter().enumerate() {
        let row = &out.rows[i][0];
        print!(
            "{:>6} {:>9} {:>10}",
            lane.opt.model.name(),
            lane.speeds[0],
            lane.phys.viscosity
        );
        if row.status != Status::Ok || reference[i].status != crate::observe::moments::STATUS_OK {
            println!(
                "  not comparable: GPU {} / CPU status {}",
                row.status.name(),
                reference[i].status
            );
            worst[0] = f64::INFINITY;
            continue;
        }
        for (j, (name, _)) in TOLERANCES.iter().enumerate() {
            let (a, b) = (get(&row.m, name), get(&reference[i], name));
            let d = (a - b).abs() / b.abs().max(1e-300);
            worst[j] = worst[j].max(d);
            print!(" {d:>10.2e}");
        }
        println!();
    }
    print!("{:>27}", "tolerance");
    for (_, t) in TOLERANCES {
        print!(" {t:>10.1e}");
    }
    println!();
    let fails: Vec<String> = TOLERANCES
        .iter()
        .zip(&worst)
        .filter(|((_, t), w)| **w > *t)
        .map(|((n, t), w)| format!("{n} {w:.2e} > {t:.1e}"))
        .collect();
    if fails.is_empty() {
        println!("all within tolerance");
        Ok(())
    } else {
        Err(Failure::Check(format!(
            "{} (near jumps or in chaotic regimes trajectories legitimately diverge: check periodic points)",
            fails.join(", ")
        )))
    }
}
