//! `gearlube-gpu orbit CONFIG --speed RPM [--start DTE,RATE] [--period N]`:
//! one periodic orbit refined by shooting (`orbit::refine`) from a given
//! guess, stable or not (an unstable orbit, a saddle between two
//! attractors, is reachable only this way: no window settles on it),
//! printed with its Floquet multipliers; its one-period trace as CSV with
//! a manifest, and with `--plot` the orbit in the phase plane with its
//! section point.
//!
//! Without `--start` the guess is the config's window from static
//! equilibrium: its last section point and its period (as `[diagnostics]
//! orbits` seeds a grid row). The operating point is the config's base
//! values (its `[grid]` axes are not swept).

use crate::config::{self, ConfigError};
use crate::engine::{self, Backend, Integrated, Kernels};
use crate::observe::{Diagnostics, poincare};
use crate::orbit::{Newton, Orbit, Seed, refine};
use crate::report;
use crate::schedule::Lane;
use crate::session::Failure;
use crate::solver::{Start, Window, run_lane};
use crate::stepping::Stepping;
use anyhow::anyhow;
use std::path::Path;

/// What the command was asked.
pub struct Request<'a> {
    pub config: &'a Path,
    pub speed: f64,
    /// (DTE in m, not its deviation; rate in m/s)
    pub start: Option<(f64, f64)>,
    pub period: Option<u32>,
    pub output: &'a Path,
    pub backend: Backend,
    pub adapter: Option<&'a str>,
    pub knobs: &'a crate::knobs::Knobs,
    pub plot: bool,
    pub force: bool,
}

fn config_error(cfg: &config::Config, key: &str, message: String) -> Failure {
    Failure::Config(ConfigError {
        file: cfg.file.display().to_string(),
        key: key.into(),
        message,
    })
}

/// One period of the orbit, sampled every dt from ψ = 0 (t = 0 is the
/// fixed point): (t, DTE, rate).
fn one_period(lane: &Lane, sim: &config::Simulation, substeps: u32, o: &Orbit) -> Vec<[f64; 3]> {
    let p = crate::model::Params::<f64>::new(&lane.phys, &lane.opt);
    let speeds = engine::lane_speeds::<f64>(lane, sim, substeps);
    let mut st = crate::stepping::fixed::<f64>(sim.stepping, sim.contact_events, sim.dt, substeps);
    let n = (o.period as f64 * o.mesh_period / sim.dt).floor() as u32;
    let dte_static = lane.phys.derived().dte_static;
    let mut rows = vec![[0.0, o.x[0] + dte_static, o.x[1]]];
    if n > 0 {
        run_lane(
            &p,
            &speeds,
            Window {
                discard: 0,
                average: n,
            },
            st.as_mut(),
            Start {
                e: o.x[0],
                v: o.x[1],
                ..Start::default()
            },
            |s| rows.push([s.index as f64 * sim.dt, s.e + dte_static, s.v]),
        );
    }
    rows
}

fn describe(z: [f64; 2]) -> String {
    let m = z[0].hypot(z[1]);
    if z[1] == 0.0 {
        format!("{:.6} (|μ| = {m:.6})", z[0])
    } else {
        format!(
            "{:.6} {} {:.6}i (|μ| = {m:.6})",
            z[0],
            if z[1] < 0.0 { '-' } else { '+' },
            z[1].abs()
        )
    }
}

/// The operating point's lane, checked: mesh-locked stepping, a speed, a
/// period.
pub fn point(cfg: &config::Config, speed: f64, period: Option<u32>) -> Result<Lane, Failure> {
    if cfg.sim.stepping != Stepping::MeshLocked {
        return Err(config_error(
            cfg,
            "[simulation] stepping",
            "the orbit command needs \"mesh-locked\": an orbit is a fixed point of the map at mesh phase 0, a step boundary only when the steps are locked to the mesh cycle".into(),
        ));
    }
    if !(speed > 0.0 && speed.is_finite()) {
        return Err(config_error(
            cfg,
            "--speed",
            format!("{} is not a speed (rpm > 0)", speed),
        ));
    }
    if period == Some(0) {
        return Err(config_error(
            cfg,
            "--period",
            "0 is not a period: 1 or more mesh cycles".into(),
        ));
    }
    let lane = Lane {
        phys: cfg.phys.clone(),
        opt: cfg.opt,
        speeds: vec![speed],
        ..Lane::default()
    };
    crate::config::validate_instance(cfg, &lane.phys, Some(speed))?;
    Ok(lane)
}

/// A refined orbit: its guess, the result, and one period of its trace.
pub struct Found {
    pub lane: Lane,
    pub speed: f64,
    pub o: Orbit,
    pub period: u32,
    /// where the guess came from
    pub from: String,
    /// the guess (deviation from static DTE, rate)
    pub x: [f64; 2],
    /// what ran the maps
    pub backend: String,
    pub newton: Newton,
    /// (t, DTE, rate) from the fixed point, one period
    pub rows: Vec<[f64; 3]>,
    pub substeps: u32,
    pub wall_s: f64,
}

/// Refines the orbit of `lane` from `start` (DTE, rate), or from the
/// window's last section point. `stop()` true ends it after the chunk in
/// flight of the window or between Newton iterations (`stop::Interrupted`).
#[allow(clippy::too_many_arguments)]
pub fn compute(
    cfg: &config::Config,
    lane: Lane,
    start: Option<(f64, f64)>,
    period: Option<u32>,
    backend: Backend,
    adapter: Option<&str>,
    knobs: &crate::knobs::Knobs,
    stop: &(dyn Fn() -> bool + Sync),
    warn: &dyn Fn(&str),
) -> Result<Found, Failure> {
    let speed = lane.speeds[0];
    let gpu = crate::session::open_backend_warned(cfg, backend, adapter, knobs, warn)?;
    let kernels = match &gpu {
        Some(g) => Some(Kernels::new(g, cfg.sim.precision).map_err(Failure::Run)?),
        None => None,
    };
    let g = gpu.as_ref().zip(kernels.as_ref());
    let derived = lane.phys.derived();
    let t0 = std::time::Instant::now();
    // the guess
    let (x, period, from) = match start {
        Some((dte, rate)) => (
            [dte - derived.dte_static, rate],
            period.unwrap_or(1),
            "--start".to_string(),
        ),
        None => {
            let sim = config::Simulation {
                diag: Diagnostics {
                    poincare_points: cfg.sim.diag.poincare_points.max(64),
                    ..Diagnostics::none()
                },
                ..cfg.sim.clone()
            };
            let Integrated {
                tasks, warnings, ..
            } = engine::integrate(std::slice::from_ref(&lane), &sim, g, &|_, _| {}, stop)
                .map_err(Failure::Run)?;
            for w in warnings {
                warn(&w);
            }
            let pt = &tasks[0].points[0];
            if tasks[0].end.is_none() {
                return Err(Failure::Run(anyhow!(
                    "the window from static equilibrium diverged at {} rpm",
                    speed
                )));
            }
            let floor = poincare::period_floor(
                crate::engine::Arithmetic::of(gpu.is_some(), cfg.sim.precision).is_f32(),
                cfg.sim.contact_events == crate::stepping::ContactEvents::Located,
            );
            let (found, _) = poincare::classify(&pt.sections, derived.omega_n, floor);
            let period = match (period, found) {
                (Some(n), _) => n,
                (None, 0) => {
                    return Err(Failure::Run(anyhow!(
                        "the window from static equilibrium found no period at {} rpm (not settled, or not periodic): give --period N, and --start DTE,RATE for the guess",
                        speed
                    )));
                }
                (None, n) => n,
            };
            (
                *pt.sections.last().expect("a section"),
                period,
                format!("the window's last section point (period {found})"),
            )
        }
    };
    let f32_maps = crate::engine::Arithmetic::of(gpu.is_some(), cfg.sim.precision).is_f32();
    let newton = Newton::for_precision(f32_maps);
    let seed = Seed {
        lane: lane.clone(),
        x,
        period,
    };
    let o = refine(std::slice::from_ref(&seed), &cfg.sim, g, &newton, stop)
        .map_err(Failure::Run)?
        .remove(0);
    let wall_s = t0.elapsed().as_secs_f64();
    let backend = match &gpu {
        Some(g) => format!(
            "{} ({})",
            g.desc.name,
            crate::engine::Arithmetic::of(true, cfg.sim.precision).rows()
        ),
        None => "CPU (f64 RK4)".into(),
    };
    // the trace: one period on the CPU path in f64 from the fixed point
    let (substeps, _, _) = engine::plan_substeps(std::slice::from_ref(&lane), &cfg.sim);
    let rows = one_period(&lane, &cfg.sim, substeps[0], &o);
    Ok(Found {
        lane,
        speed,
        o,
        period,
        from,
        x,
        backend,
        newton,
        rows,
        substeps: substeps[0],
        wall_s,
    })
}

impl Found {
    /// "stable", or how it is unstable.
    pub fn kind(&self) -> String {
        let outside = self
            .o
            .multipliers
            .iter()
            .filter(|z| z[0].hypot(z[1]) > 1.0)
            .count();
        match (self.o.stable(), outside) {
            (true, _) => "stable".to_string(),
            (false, 1) => "unstable: a saddle, one multiplier outside the unit circle".to_string(),
            (false, n) => format!("unstable: {n} multipliers outside the unit circle"),
        }
    }

    /// The one-period trace, every number as `{:e}` writes it (the CLI's
    /// CSV is written from it).
    pub fn table(&self) -> crate::report::frame::Frame {
        use crate::report::columns::Cell;
        use crate::report::frame::{ColumnKind::Exp, Frame};
        let mut t = Frame::typed(&[("t_s", Exp), ("dte", Exp), ("dte_rate", Exp)]);
        for row in &self.rows {
            t.push_row(row.iter().map(|&x| Cell::Real(x)).collect());
        }
        t
    }

    pub fn manifest(&self, config_file: &str) -> serde_json::Value {
        let (lane, o, x, newton, period) = (&self.lane, &self.o, self.x, &self.newton, self.period);
        let derived = lane.phys.derived();
        serde_json::json!({
            "tool": "gearlube-gpu",
            "version": env!("CARGO_PKG_VERSION"),
            "command": "orbit",
            "argv": std::env::args().collect::<Vec<_>>(),
            "config_file": config_file,
            "model": lane.opt.model.name(),
            "speed_rpm": self.speed,
            "backend": self.backend,
            "guess": { "from": self.from, "dte": x[0] + derived.dte_static, "rate": x[1] },
            "newton": { "tolerance_m": newton.tolerance, "offset_m": newton.offset, "max_iterations": newton.max_iterations },
            "orbit": {
                "period": period,
                "converged": o.converged,
                "dte": o.x[0] + derived.dte_static,
                "rate": o.x[1],
                "residual_m": o.residual,
                "iterations": o.iterations,
                "multipliers": o.multipliers,
                "jacobian": o.jacobian,
                "stability": if o.stable() { "stable" } else { "unstable" },
                "floquet_exponent": o.floquet_exponent(),
            },
            "trace": {
                "rows": self.rows.len(),
                "t": "from the fixed point at psi = 0, every dt, one period (the CPU path, f64 RK4, the run's stepping and substeps)",
                "substeps": self.substeps,
            },
            "wall_time_s": self.wall_s,
        })
    }

    fn print(&self) {
        let (lane, o, newton, period, from, backend) = (
            &self.lane,
            &self.o,
            &self.newton,
            self.period,
            &self.from,
            &self.backend,
        );
        let derived = lane.phys.derived();
        let kind = self.kind();
        let speed = self.speed;
        println!(
            "{} {} rpm, period {period}, from {from}, on {backend}:",
            lane.opt.model.name(),
            speed
        );
        if o.converged {
            println!(
                "  fixed point at ψ = 0: DTE {:.9e} m (deviation {:.6e} m), rate {:.9e} m/s",
                o.x[0] + derived.dte_static,
                o.x[0],
                o.x[1]
            );
        } else {
            println!(
                "  NOT CONVERGED after {} iterations (|F| = {:.3e} m > {:.0e}): the last iterate is DTE {:.9e} m, rate {:.9e} m/s",
                o.iterations,
                o.residual,
                newton.tolerance,
                o.x[0] + derived.dte_static,
                o.x[1]
            );
        }
        println!(
            "  |P_{period}(x) - x| = {:.3e} m after {} Newton iterations",
            o.residual, o.iterations
        );
        println!("  multiplier 1: {}", describe(o.multipliers[0]));
        println!("  multiplier 2: {}", describe(o.multipliers[1]));
        println!("  {kind}; Floquet exponent {:.2} 1/s", o.floquet_exponent());
    }
}

pub fn run(r: &Request) -> Result<(), Failure> {
    let cfg = config::load(r.config)?;
    let lane = point(&cfg, r.speed, r.period)?;
    report::check_writable(r.output, r.force)?;
    let png = report::sibling(r.output, "_phase.png");
    if r.plot {
        report::check_writable(&png, r.force)?;
    }
    let stop = crate::session::stop_flag();
    let f = compute(
        &cfg,
        lane,
        r.start,
        r.period,
        r.backend,
        r.adapter,
        r.knobs,
        &|| stop.load(std::sync::atomic::Ordering::SeqCst),
        &|w| eprintln!("warning: {w}"),
    )?;
    f.print();
    report::write_atomic(r.output, f.table().csv().as_bytes()).map_err(Failure::Run)?;
    let man = f.manifest(&r.config.display().to_string());
    report::write_atomic(
        &report::sibling(r.output, ".manifest.json"),
        serde_json::to_string_pretty(&man)
            .map_err(|e| Failure::Run(e.into()))?
            .as_bytes(),
    )
    .map_err(Failure::Run)?;
    if r.plot {
        report::orbit_plot::phase_plane(
            &png,
            &f.rows,
            f.lane.phys.derived().b,
            &f.o,
            &f.lane,
            r.speed,
        )
        .map_err(Failure::Run)?;
        eprintln!("plot: {}", png.display());
    }
    eprintln!("orbit -> {}", r.output.display());
    Ok(())
}
