//! `gearlube-gpu basins`: the basins of attraction of one operating point.
//! A regular N × N grid of starts over `[starts] dte_range` × `rate_range`
//! (cell centres, the mesh phase at `phase_range`'s low end) runs in one
//! pass, the census (`report::census`) sorts the starts into attractors,
//! and the CSV lists every start with its attractor; `--plot` draws the
//! classic basin image, coloured by attractor.
//!
//! The operating point is the config's base values with any single-valued
//! `[grid]` axis applied, at `--speed`; a `[grid]` axis with more values
//! than one is an error (pick the point in the config).

use crate::config::{self, AxisKey, AxisValues, Config, ConfigError};
use crate::engine::{self, Backend};
use crate::observe::lyapunov::motion;
use crate::report;
use crate::schedule::Lane;
use crate::schedule::starts::{Initial, phase_u32, ranges};
use crate::session::Failure;
use std::path::Path;
use std::sync::atomic::Ordering;

/// Most cells a side (1024² = 1,048,576 instances).
pub const MAX_RESOLUTION: u32 = 1024;

fn cfg_err(cfg: &Config, key: &str, message: String) -> Failure {
    Failure::Config(ConfigError {
        file: cfg.file.display().to_string(),
        key: key.into(),
        message,
    })
}

/// The point's lane template: the config's base values, single-valued grid
/// axes applied, at `speed`.
fn point(cfg: &Config, speed: f64) -> Result<Lane, Failure> {
    let mut lane = Lane {
        phys: cfg.phys.clone(),
        opt: cfg.opt,
        speeds: vec![speed],
        ..Lane::default()
    };
    for a in cfg.grid.as_deref().unwrap_or(&[]) {
        if a.key == AxisKey::Speed {
            continue;
        }
        if a.values.len() != 1 {
            return Err(cfg_err(
                cfg,
                &format!("[grid] {}", a.key.name()),
                format!(
                    "{} values: basins runs one operating point; give it one value (or none)",
                    a.values.len()
                ),
            ));
        }
        match (&a.key, &a.values) {
            (AxisKey::Model, AxisValues::Models(m)) => lane.opt.model = m[0],
            (AxisKey::Param(k), AxisValues::Numbers(v)) => {
                *(config::param_spec(k).expect("known").field)(&mut lane.phys) = v[0]
            }
            _ => {}
        }
    }
    config::validate_instance(cfg, &lane.phys, Some(speed))?;
    Ok(lane)
}

/// The N × N lanes, start index = row · N + column, DTE along the columns,
/// the rate along the rows.
pub fn lanes(cfg: &Config, speed: f64, n: u32) -> Result<Vec<Lane>, Failure> {
    let base = point(cfg, speed)?;
    let (de, dv, dp) = ranges(&cfg.starts, &base.phys);
    let at = |r: [f64; 2], k: u32| r[0] + (k as f64 + 0.5) / n as f64 * (r[1] - r[0]);
    let psi = phase_u32(dp[0]);
    let mut out = Vec::with_capacity((n * n) as usize);
    for row in 0..n {
        for col in 0..n {
            out.push(Lane {
                start: row * n + col,
                init: Initial {
                    e: at(de, col),
                    v: at(dv, row),
                    psi,
                    ..Initial::default()
                },
                ..base.clone()
            });
        }
    }
    Ok(out)
}

/// What a basins run asks beyond its config: the starts' orbits, which the
/// census compares.
const ASKS: engine::Asks = engine::Asks {
    sections: false,
    orbits: true,
};

/// The starts of one operating point, checked: the lanes `compute` runs.
pub fn prepare(
    cfg: &Config,
    speed: f64,
    resolution: u32,
    knobs: &crate::knobs::Knobs,
) -> Result<Vec<Lane>, Failure> {
    if !(2..=MAX_RESOLUTION).contains(&resolution) {
        return Err(Failure::Config(ConfigError {
            file: cfg.file.display().to_string(),
            key: "--resolution".into(),
            message: format!("{resolution} is not allowed: 2..={MAX_RESOLUTION} cells a side"),
        }));
    }
    let lanes = lanes(cfg, speed, resolution)?;
    if !knobs.unsafe_chunk {
        crate::engine::validate_chunk(cfg, &lanes)?;
    }
    Ok(lanes)
}

/// A finished basin run: every start's row, the census, a line per
/// attractor.
pub struct Basins {
    pub lanes: Vec<Lane>,
    pub out: engine::Outcome,
    pub census: Vec<report::census::PointCensus>,
    pub legend: Vec<String>,
}

/// Runs the starts of `prepare` and sorts them into attractors.
#[allow(clippy::too_many_arguments)]
pub fn compute(
    cfg: &Config,
    lanes: Vec<Lane>,
    backend: Backend,
    adapter: Option<&str>,
    knobs: &crate::knobs::Knobs,
    progress: engine::Progress,
    stop: &(dyn Fn() -> bool + Sync),
    warn: &dyn Fn(&str),
) -> Result<Basins, Failure> {
    let gpu = crate::session::open_backend_warned(cfg, backend, adapter, knobs, warn)?;
    // the census compares the starts' orbits; with `[diagnostics] orbits`
    // every start's orbit is refined, and told apart by it
    let sim = ASKS.apply(&cfg.sim);
    let out = engine::execute_posted(
        &lanes,
        &sim,
        gpu.as_ref(),
        progress,
        stop,
        warn,
        crate::orbit::post_for(&sim),
    )?;
    let census = report::census::census(&lanes, &out.rows);
    let c = &census[0];
    let legend: Vec<String> = c
        .attractors
        .iter()
        .enumerate()
        .map(|(a, m)| {
            let r = &out.rows[m[0]][0];
            if r.status != engine::Status::Ok {
                return format!(
                    "{a}: diverged, {:.1}% of the starts",
                    100.0 * m.len() as f64 / c.count as f64
                );
            }
            // the orbit's multipliers where it was refined
            let mu = r
                .diag
                .orbit
                .filter(|o| o.converged)
                .map(|o| {
                    format!(
                        ", μ1 {:.3}{:+.3}i",
                        o.multipliers[0][0], o.multipliers[0][1]
                    )
                })
                .unwrap_or_default();
            let period = r.diag.orbit.map_or(r.diag.period, |o| o.motion_period());
            format!(
                "{a}: ODTE {:.3} µm, {}{mu}, separated {:.0}%, basin {:.1}%",
                r.m.odte * 1e6,
                motion(period, r.diag.lyapunov),
                100.0 * r.m.separated_fraction,
                100.0 * m.len() as f64 / c.count as f64
            )
        })
        .collect();
    Ok(Basins {
        lanes,
        out,
        census,
        legend,
    })
}

impl Basins {
    /// Every start with its attractor (the CLI's CSV is written from it).
    pub fn table(&self, cfg: &Config) -> report::frame::Frame {
        report::csv_out::all_starts_table(
            &self.lanes,
            &self.out.rows,
            &self.census,
            &self.layout(cfg),
        )
    }

    pub fn layout<'a>(&self, cfg: &'a Config) -> report::csv_out::Layout<'a> {
        report::csv_out::Layout::new(&[], false, &cfg.sim.diag, self.out.info.rows_f32())
    }

    pub fn manifest(
        &self,
        cfg: &Config,
        speed: f64,
        resolution: u32,
        output: &str,
    ) -> report::manifest::Manifest {
        // the settings the run used (`compute`'s asks)
        let run = Config {
            sim: ASKS.apply(&cfg.sim),
            ..cfg.clone()
        };
        let mut man = report::manifest::build(
            &run,
            "basins",
            output,
            self.lanes.len(),
            self.lanes.len(),
            &self.out.info,
        );
        man.rest.insert(
            "basins".into(),
            serde_json::json!({
                "speed_rpm": speed,
                "resolution": resolution,
                "attractors": self.census[0].attractors.len(),
            }),
        );
        man
    }
}

#[allow(clippy::too_many_arguments)]
pub fn run(
    config: &Path,
    speed: f64,
    resolution: u32,
    output: &Path,
    backend: Backend,
    adapter: Option<&str>,
    knobs: &crate::knobs::Knobs,
    plot: bool,
    force: bool,
) -> Result<(), Failure> {
    let cfg = config::load(config)?;
    let lanes = prepare(&cfg, speed, resolution, knobs)?;
    report::check_writable(output, force)?;
    let png = output.with_extension("png");
    if plot {
        report::check_writable(&png, force)?;
    }
    let per = cfg.sim.samples_per_point();
    let pb = crate::session::progress_bar(per * lanes.len() as u64, "basins");
    let stop = crate::session::stop_flag();
    let b = compute(
        &cfg,
        lanes,
        backend,
        adapter,
        knobs,
        &|d, _| pb.set_position(d),
        &|| stop.load(Ordering::SeqCst),
        &|w| eprintln!("warning: {w}"),
    );
    pb.finish_and_clear();
    let b = b?;
    report::write_atomic(output, b.table(&cfg).csv().as_bytes())?;
    let man = b.manifest(&cfg, speed, resolution, &output.display().to_string());
    report::write_manifest(output, &man)?;
    let (c, lanes, legend) = (&b.census[0], &b.lanes, &b.legend);
    if plot {
        let (de, dv, _) = ranges(&cfg.starts, &lanes[0].phys);
        let dte_static = lanes[0].phys.derived().dte_static;
        report::dynamics_plots::basin_image(
            &png,
            &report::dynamics_plots::Basins {
                title: format!(
                    "Basins of attraction at {speed} rpm ({} stepping) — {}",
                    cfg.sim.stepping.name(),
                    report::plots::describe(&lanes[0], &["model", "viscosity", "film_width"])
                ),
                n: resolution as usize,
                dte_um: [(dte_static + de[0]) * 1e6, (dte_static + de[1]) * 1e6],
                rate: dv,
                attractor: c.of_start(),
                legend: legend.clone(),
            },
        )?;
        eprintln!("plot: {}", png.display());
    }
    for l in legend {
        eprintln!("  {l}");
    }
    eprintln!(
        "{} starts at {speed} rpm {} -> {} ({} attractors)",
        lanes.len(),
        b.out.info.summary(),
        output.display(),
        c.attractors.len()
    );
    Ok(())
}
