//! `gearlube-gpu check`: a sample of the grid on the GPU and on the adaptive
//! f64 RK45, side by side, with stated tolerances.
//!
//! The sample is stratified: the i-th instance takes, along each axis, the
//! value at the i-th point of a Halton sequence (the model axis in base 2,
//! so that the models take turns; the others in bases 3, 5, 7, …), so a few
//! samples already cover every model and the whole range of every axis.
//! Both sides run a Poincaré section and the Lyapunov shadow, whatever
//! the config's `[diagnostics]`: where the reference is periodic, the GPU
//! must find its period and its exponent (within `EXPONENT_REL` +
//! `EXPONENT_ABS`), at impacting points as at contact points; where it is
//! chaotic, trajectories legitimately diverge and only the statistics can
//! agree, with the looser tolerances of `CHAOTIC`.

use crate::config::{self, Axis, Config};
use crate::engine::{self, Backend, Status};
use crate::knobs::Knobs;
use crate::model::{Params, Speed};
use crate::observe::lyapunov::motion;
use crate::observe::{Diagnostics, poincare};
use crate::schedule::Lane;
use crate::session::Failure;
use crate::solver::rk45::Rk45;
use crate::solver::{Metrics, Start, Window, run_lane_stoppable};
use rayon::prelude::*;
use std::path::Path;

/// (name, tolerance). RDTE and ODTE: MODEL.md §8 measured RK4 at dt = 1e-5
/// within 1e-5 (RDTE) and 0.05–0.3% (ODTE) of an accurate solver on
/// periodic points in contact; f32 adds ~1e-7. The others follow the same
/// waveform: the mean like RDTE; std like ODTE's first-order error. Where
/// the flanks separate, sample-locked RK4 straddles the contact jumps at a
/// different place every cycle, and the mean of DTE and the extremes move
/// with it: over all 64 instances of configs/paper.toml (sample-locked,
/// f32 on lavapipe against RK45) RDTE and the mean measured up to 1.34e-4
/// (MWF 0.052 Pa s, 2011 rpm), ODTE 3.9e-3, std 3.1e-3, min 5.3e-3 (MWF
/// 0.052 Pa s, 3989 rpm: a single extreme sample), max 2.5e-3. About 1.5-2x
/// those: `check` is a verdict on the engine, and an RK4 this far from RK45
/// is worth a look.
pub const TOLERANCES: [(&str, f64); 6] = [
    ("rdte", 2e-4),
    ("odte", 5e-3),
    ("dte_mean", 2e-4),
    ("dte_std", 5e-3),
    ("dte_min", 1e-2),
    ("dte_max", 5e-3),
];

/// Where the reference is chaotic: its statistics over the window against
/// the GPU's, another trajectory on the same attractor, and a chaotic
/// window's statistics scatter from one trajectory to the next. Measured:
/// CPU f64 against GPU f32 RK4 on the chaotic points of the MWF η = 0.25
/// Pa s down sweeps (4000-sample windows): RDTE and mean up to 1.2e-3, ODTE
/// 8e-4, std 2e-3, min 7.1e-2, max 3.3e-3; RK45 against GPU f32 from static
/// equilibrium (MWF, 10 N m, 1551 and 1629 rpm, 10,000 samples): RDTE and
/// mean 2.6e-4, ODTE 1.5e-2 and 3.9e-2, std 5.4e-2, min 6.3e-4, max 5.7e-5.
/// At 1710 rpm there the two land on motions whose std differs by 87%:
/// beyond any tolerance, and worth the user's eye (a longer window, or the
/// attractor census).
pub const CHAOTIC: [(&str, f64); 6] = [
    ("rdte", 2e-3),
    ("odte", 0.15),
    ("dte_mean", 2e-3),
    ("dte_std", 0.15),
    ("dte_min", 0.3),
    ("dte_max", 2e-2),
];

/// The exponent where the reference is periodic: the GPU's within 3% +
/// 20 1/s of it. Measured on configs/paper.toml and the impacting points
/// of tests/events.rs (mesh-locked, contact located, GPU f32 against RK45
/// at `REFERENCE_RTOL`): at most 1.7% + 4 1/s. With contact stepped, a
/// straddled contact jump moved the instance and its shadow apart by far
/// more than d0 and the exponent scattered by up to 92% at impacting
/// points: there `check` reports, and fails on, the stepped map.
pub const EXPONENT_REL: f64 = 0.03;
pub const EXPONENT_ABS: f64 = 20.0;

/// The reference's tolerance: RK45 at 1e-9 resolves its shadow's 1e-11 m
/// offset to ~1e-3 a step, and its exponent scattered by 2% (MWF 3989 rpm
/// 0.25 Pa s); at 1e-10 by 0.3%, for 1.5x the steps.
pub const REFERENCE_RTOL: f64 = 1e-10;
/// The GPU's refined fixed points against RK45's own shooting (m, the rate
/// as v/ω_n): the RK4 map's error, up to 2.3e-10 m at impacting points
/// with 4 substeps (tests/orbits.rs) and 16 times that with 2 (what "auto"
/// gives the paper's gear; measured 2.4e-9 m at MWF 2011 rpm), and f32's
/// rounding of a map (~1e-11 m).
pub const ORBIT_X: f64 = 1e-8;
/// Their multipliers (largest |Δμ|): RK4 against RK45 up to 1.5e-3, f32
/// against f64 up to 9e-4 at the impacting points of tests/orbits.rs, but
/// up to 0.09 on heavily impacting orbits near a graze, where the map
/// curves within the difference's offset (README: periodic orbits).
pub const ORBIT_MU: f64 = 0.1;

/// A metric of the table above by name.
fn get(m: &Metrics<f64>, name: &str) -> f64 {
    m.get(name).expect("a metric name")
}

/// The radical inverse of i in base b (the Halton sequence's coordinate).
fn halton(mut i: usize, b: usize) -> f64 {
    let (mut f, mut r) = (1.0, 0.0);
    while i > 0 {
        f /= b as f64;
        r += f * (i % b) as f64;
        i /= b;
    }
    r
}

/// Indices into the grid's lanes (the product of `axes`, the first axis
/// outermost) of `n` instances spread over every axis; fewer when the grid
/// has fewer.
pub fn stratified(axes: &[Axis], total: usize, n: usize) -> Vec<usize> {
    const PRIMES: [usize; 12] = [2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37];
    let sizes: Vec<usize> = axes.iter().map(|a| a.values.len().max(1)).collect();
    // bases: the model axis 2, the others in order
    let mut bases = vec![0; axes.len()];
    let mut next = 0;
    if let Some(m) = axes.iter().position(|a| a.key == config::AxisKey::Model) {
        bases[m] = PRIMES[0];
        next = 1;
    }
    for b in bases.iter_mut().filter(|b| **b == 0) {
        *b = PRIMES[next.min(PRIMES.len() - 1)];
        next += 1;
    }
    let mut out: Vec<usize> = vec![];
    let want = n.min(total);
    let mut i = 1;
    while out.len() < want && i <= 64 * total.max(1) {
        let mut idx = 0;
        for (j, &s) in sizes.iter().enumerate() {
            let k = ((halton(i, bases[j]) * s as f64) as usize).min(s - 1);
            idx = idx * s + k;
        }
        if !out.contains(&idx) {
            out.push(idx);
        }
        i += 1;
    }
    out
}

/// A GPU-side parameter skewed by a factor for the test that `check` fails
/// on a wrong engine (`GEARLUBE_CHECK_SKEW=key:factor`, e.g.
/// `damping_ratio:1.01`, `Knobs::check_skew`): never set outside tests.
fn skew(lanes: &mut [Lane], knobs: &Knobs) -> Result<(), Failure> {
    let Some(s) = knobs.check_skew.as_deref() else {
        return Ok(());
    };
    let bad = || {
        Failure::Run(anyhow::anyhow!(
            "GEARLUBE_CHECK_SKEW={s}: expected key:factor"
        ))
    };
    let (k, f) = s.split_once(':').ok_or_else(bad)?;
    let f: f64 = f.parse().map_err(|_| bad())?;
    let spec = config::param_spec(k).ok_or_else(bad)?;
    for l in lanes {
        *(spec.field)(&mut l.phys) *= f;
    }
    eprintln!("check: the GPU runs with {k} x {f} (GEARLUBE_CHECK_SKEW)");
    Ok(())
}

struct Reference {
    m: Metrics<f64>,
    period: u32,
    exponent: f64,
}

/// The reference of one instance; None: `stop` said stop on the way.
fn reference(cfg: &Config, lane: &Lane, stop: &(dyn Fn() -> bool + Sync)) -> Option<Reference> {
    let p: Params<f64> = Params::new(&lane.phys, &lane.opt);
    let sp = [Speed::new(
        lane.speeds[0],
        lane.phys.teeth_pinion,
        cfg.sim.dt,
        1,
    )];
    let mut st = Rk45::new(&p, cfg.sim.dt, REFERENCE_RTOL);
    let diag = Diagnostics {
        poincare_points: 64,
        harmonics: vec![],
        lyapunov: true,
        lyapunov_offset: None,
        observers: vec![],
        orbits: false,
    };
    // RK45 in f64 is the slow half of a check: it stops within its window
    let (pts, _) = run_lane_stoppable(
        &p,
        &sp,
        Window {
            discard: cfg.sim.discard,
            average: cfg.sim.average,
        },
        &diag,
        &mut st,
        Start::default(),
        None,
        stop,
    )?;
    let omega_n = lane.phys.derived().omega_n;
    // RK45 at rtol 1e-9 steps every cycle differently: a periodic orbit
    // repeats in its section to ~1e-13 m, above the f64 floor of RK4
    let (period, _) = poincare::classify(&pts[0].sections, omega_n, 1e-11);
    Some(Reference {
        m: pts[0].m,
        period,
        exponent: pts[0].lyap.unwrap_or(f64::NAN) / (cfg.sim.average as f64 * cfg.sim.dt),
    })
}

/// One sampled instance, GPU against the reference.
#[derive(Clone, Debug)]
pub struct Sample {
    pub model: &'static str,
    pub speed_rpm: f64,
    pub viscosity: f64,
    /// the extra swept parameters, in `extra_columns` order
    pub extra: Vec<f64>,
    /// None: an instance diverged on one side (GPU status, CPU status)
    pub compared: Result<Compared, (String, u32)>,
}

/// The two sides of a sample where both finished.
#[derive(Clone, Debug)]
pub struct Compared {
    /// relative differences, in `TOLERANCES` order
    pub diffs: [f64; 6],
    pub gpu_motion: String,
    pub gpu_exponent: f64,
    pub reference_motion: String,
    pub reference_exponent: f64,
    pub chaotic: bool,
    /// a periodic reference whose period or exponent the GPU missed
    pub motion_differs: bool,
}

/// What `check` measured and decided.
pub struct Comparison {
    /// the header line: adapter, precision, stepping, contact events
    pub title: String,
    pub extra: Vec<&'static str>,
    pub samples: Vec<Sample>,
    /// the worst difference per metric, (periodic, chaotic)
    pub worst: [[f64; 6]; 2],
    /// `[diagnostics] orbits`: the orbit table's lines
    pub orbit_lines: Vec<String>,
    /// why it failed; empty: all within tolerance
    pub failures: Vec<String>,
    motion_fails: usize,
}

/// The sample on the GPU and on the reference, compared (nothing printed).
/// `stop()` true ends it after the GPU's dispatch in flight or within a
/// reference's window (`stop::Interrupted`).
pub fn compare(
    cfg: &Config,
    samples: usize,
    adapter: Option<&str>,
    knobs: &Knobs,
    stop: &(dyn Fn() -> bool + Sync),
    warn: &dyn Fn(&str),
) -> Result<Comparison, Failure> {
    let all = crate::schedule::grid_lanes(cfg)?;
    if !knobs.unsafe_chunk {
        crate::engine::validate_chunk(cfg, &all)?;
    }
    let axes = cfg.grid.as_deref().unwrap_or(&[]);
    let lanes: Vec<Lane> = stratified(axes, all.len(), samples.max(1))
        .into_iter()
        .map(|i| all[i].clone())
        .collect();
    let gpu = crate::session::open_backend_warned(cfg, Backend::Gpu, adapter, knobs, warn)?
        .expect("gpu backend");
    let mut gpu_lanes = lanes.clone();
    skew(&mut gpu_lanes, knobs)?;
    // a section and the exponent on the GPU too, to hold its periods and
    // exponents to the reference's
    let sim = crate::config::Simulation {
        diag: Diagnostics {
            poincare_points: cfg.sim.diag.poincare_points.max(64),
            lyapunov: true,
            ..cfg.sim.diag.clone()
        },
        ..cfg.sim.clone()
    };
    // with `[diagnostics] orbits` the GPU's rows are refined as a grid's
    let out = engine::execute_posted(
        &gpu_lanes,
        &sim,
        Some(&gpu),
        &|_, _| {},
        stop,
        warn,
        crate::orbit::post_for(&sim),
    )?;
    let refs: Vec<Reference> = lanes
        .par_iter()
        .map(|l| reference(cfg, l, stop))
        .collect::<Option<_>>()
        .ok_or(crate::stop::Interrupted)
        .map_err(|e| Failure::Run(e.into()))?;
    let title = format!(
        "GPU ({}, {}, {} stepping, contact {}) against CPU RK45 f64 (rtol {REFERENCE_RTOL:e}); relative differences:",
        gpu.desc.name,
        out.info.precision.label(),
        cfg.sim.stepping.name(),
        cfg.sim.contact_events.name()
    );
    let extra = crate::schedule::extra_columns(axes);
    let mut worst = [[0.0f64; 6]; 2];
    let mut bad_status = false;
    let mut motion_fails: Vec<String> = vec![];
    let mut table = vec![];
    for (i, lane) in lanes.iter().enumerate() {
        let row = &out.rows[i][0];
        let r = &refs[i];
        let mut sample = Sample {
            model: lane.opt.model.name(),
            speed_rpm: lane.speeds[0],
            viscosity: lane.phys.viscosity,
            extra: extra
                .iter()
                .map(|k| {
                    let spec = config::param_spec(k).expect("a parameter");
                    *(spec.field)(&mut lane.phys.clone())
                })
                .collect(),
            compared: Err((row.status.name().to_string(), r.m.status)),
        };
        if row.status != Status::Ok || r.m.status != crate::observe::moments::STATUS_OK {
            bad_status = true;
            table.push(sample);
            continue;
        }
        let class = motion(r.period, Some(r.exponent));
        let chaotic = class == "chaotic";
        let mut diffs = [0.0; 6];
        for (j, (name, _)) in TOLERANCES.iter().enumerate() {
            let (a, b) = (get(&row.m, name), get(&r.m, name));
            let d = (a - b).abs() / b.abs().max(1e-300);
            worst[chaotic as usize][j] = worst[chaotic as usize][j].max(d);
            diffs[j] = d;
        }
        let gx = row.diag.lyapunov.unwrap_or(f64::NAN);
        let gclass = motion(row.diag.period, row.diag.lyapunov);
        // a periodic reference: its period and exponent, as strictly at
        // impacting points as where the flanks stay in contact
        let differs = r.period > 0
            && (row.diag.period != r.period
                || !((gx - r.exponent).abs() <= EXPONENT_REL * r.exponent.abs() + EXPONENT_ABS));
        if differs {
            motion_fails.push(format!(
                "{} {} rpm: {gclass} ({gx:.0} 1/s) where the reference is {class} ({:.0} 1/s)",
                lane.opt.model.name(),
                lane.speeds[0],
                r.exponent
            ));
        }
        sample.compared = Ok(Compared {
            diffs,
            gpu_motion: gclass,
            gpu_exponent: gx,
            reference_motion: class,
            reference_exponent: r.exponent,
            chaotic,
            motion_differs: differs,
        });
        table.push(sample);
    }
    let mut fails: Vec<String> = vec![];
    for (k, tol) in [TOLERANCES, CHAOTIC].iter().enumerate() {
        for (j, (n, t)) in tol.iter().enumerate() {
            if !(worst[k][j] <= *t) {
                fails.push(format!(
                    "{n} {:.2e} > {t:.1e}{}",
                    worst[k][j],
                    if k == 1 { " (chaotic)" } else { "" }
                ));
            }
        }
    }
    let mut orbit_lines = vec![];
    if sim.diag.orbits {
        fails.extend(compare_orbits(
            cfg,
            &lanes,
            &out.rows,
            &mut orbit_lines,
            stop,
        )?);
    }
    if !motion_fails.is_empty() {
        fails.push(format!(
            "{} periodic points differ in period or exponent: {}",
            motion_fails.len(),
            motion_fails.join("; ")
        ));
    }
    if bad_status {
        fails.push("an instance diverged on one side".into());
    }
    Ok(Comparison {
        title,
        extra,
        samples: table,
        worst,
        orbit_lines,
        failures: fails,
        motion_fails: motion_fails.len(),
    })
}

impl Comparison {
    /// The table as the CLI prints it.
    pub fn print(&self) {
        println!("{}", self.title);
        print!("{:>6} {:>9} {:>10}", "model", "rpm", "viscosity");
        for k in &self.extra {
            print!(" {k:>12}");
        }
        for (name, _) in TOLERANCES {
            print!(" {name:>10}");
        }
        println!("  GPU motion (1/s) | reference motion (1/s)");
        let mut n_chaotic = 0;
        for s in &self.samples {
            print!("{:>6} {:>9} {:>10}", s.model, s.speed_rpm, s.viscosity);
            for x in &s.extra {
                print!(" {x:>12}");
            }
            let c = match &s.compared {
                Err((g, c)) => {
                    println!("  not comparable: GPU {g} / CPU status {c}");
                    continue;
                }
                Ok(c) => c,
            };
            n_chaotic += c.chaotic as usize;
            for d in c.diffs {
                print!(" {d:>10.2e}");
            }
            println!(
                "  {} ({:.0}) | {} ({:.0}){}{}",
                c.gpu_motion,
                c.gpu_exponent,
                c.reference_motion,
                c.reference_exponent,
                if c.chaotic { " *" } else { "" },
                if c.motion_differs { " !" } else { "" }
            );
        }
        let pad = 27 + 13 * self.extra.len();
        print!("{:>pad$}", "tolerance");
        for (_, t) in TOLERANCES {
            print!(" {t:>10.1e}");
        }
        println!();
        if n_chaotic > 0 {
            print!("{:>pad$}", "* chaotic: statistics");
            for (_, t) in CHAOTIC {
                print!(" {t:>10.1e}");
            }
            println!();
        }
        for l in &self.orbit_lines {
            println!("{l}");
        }
        if self.motion_fails > 0 {
            println!(
                "! periodic reference: period or exponent (tolerance {:.0}% + {EXPONENT_ABS} 1/s) differ",
                EXPONENT_REL * 100.0
            );
        }
        if self.failures.is_empty() {
            println!("all within tolerance");
        }
    }

    /// The table: a row per sample, its axes, the differences, the two
    /// motions and exponents, `chaotic`, `within` (every difference within
    /// its tolerance, the motion where the reference is periodic); a sample
    /// not comparable has its axes, `within` false and why.
    pub fn table(&self) -> crate::report::frame::Frame {
        use crate::report::columns::Cell;
        use crate::report::frame::{ColumnKind, Frame};
        use ColumnKind::{Exp, Plain, Text};
        let mut h: Vec<(String, ColumnKind)> =
            [("model", Text), ("speed_rpm", Plain), ("viscosity", Plain)]
                .map(|(n, k)| (n.to_string(), k))
                .to_vec();
        h.extend(self.extra.iter().map(|k| (k.to_string(), Plain)));
        h.extend(
            TOLERANCES
                .iter()
                .map(|(n, _)| (format!("{n}_rel_diff"), Exp)),
        );
        h.extend(
            [
                ("gpu_motion", Text),
                ("gpu_exponent", Exp),
                ("reference_motion", Text),
                ("reference_exponent", Exp),
                ("chaotic", Text),
                ("within", Text),
                ("not_comparable", Text),
            ]
            .map(|(n, k)| (n.to_string(), k)),
        );
        let kinds: Vec<(&str, ColumnKind)> = h.iter().map(|(n, k)| (n.as_str(), *k)).collect();
        let mut t = Frame::typed(&kinds);
        let flag = |b: bool| Cell::Text(if b { "true" } else { "false" });
        // an empty text is no value, as its empty CSV field reads
        let text = |s: &str| {
            if s.is_empty() {
                Cell::Empty
            } else {
                Cell::Owned(s.to_string())
            }
        };
        for s in &self.samples {
            let mut r = vec![
                Cell::Text(s.model),
                Cell::Real(s.speed_rpm),
                Cell::Real(s.viscosity),
            ];
            r.extend(s.extra.iter().map(|&x| Cell::Real(x)));
            match &s.compared {
                Ok(c) => {
                    let tol = if c.chaotic { CHAOTIC } else { TOLERANCES };
                    let within =
                        !c.motion_differs && c.diffs.iter().zip(tol).all(|(d, (_, t))| *d <= t);
                    r.extend(c.diffs.iter().map(|&d| Cell::Real(d)));
                    r.extend([
                        text(&c.gpu_motion),
                        Cell::Real(c.gpu_exponent),
                        text(&c.reference_motion),
                        Cell::Real(c.reference_exponent),
                        flag(c.chaotic),
                        flag(within),
                        Cell::Empty,
                    ]);
                }
                Err((g, c)) => {
                    // no differences, motions, exponents nor `chaotic`
                    r.extend((0..TOLERANCES.len() + 5).map(|_| Cell::Empty));
                    r.push(flag(false));
                    r.push(Cell::Owned(format!("GPU {g} / CPU status {c}")));
                }
            }
            t.push_row(r);
        }
        t
    }
}

pub fn run(
    path: &Path,
    samples: usize,
    adapter: Option<&str>,
    knobs: &Knobs,
) -> Result<(), Failure> {
    let cfg = config::load(path)?;
    let stop = crate::session::stop_flag();
    let c = compare(
        &cfg,
        samples,
        adapter,
        knobs,
        &|| stop.load(std::sync::atomic::Ordering::SeqCst),
        &|w| eprintln!("warning: {w}"),
    )?;
    c.print();
    if c.failures.is_empty() {
        Ok(())
    } else {
        Err(Failure::Check(c.failures.join(", ")))
    }
}

/// `[diagnostics] orbits`: the GPU rows' refined orbits against RK45's own
/// shooting from the GPU's fixed points (the reference's map is the flow's
/// to its tolerance); a table, and the failures beyond `ORBIT_X` and
/// `ORBIT_MU`.
fn compare_orbits(
    cfg: &Config,
    lanes: &[Lane],
    rows: &[Vec<engine::Row>],
    lines: &mut Vec<String>,
    stop: &(dyn Fn() -> bool + Sync),
) -> Result<Vec<String>, Failure> {
    use crate::orbit::{Newton, Seed, refine_with, rk45_round};
    let mut seeds = vec![];
    let mut which = vec![];
    for (i, l) in lanes.iter().enumerate() {
        if let Some(o) = rows[i][0].diag.orbit.filter(|o| o.converged) {
            let st = l.phys.derived().dte_static;
            seeds.push(Seed {
                lane: l.clone(),
                x: [o.dte - st, o.rate],
                period: o.period,
            });
            which.push((i, o));
        }
    }
    lines.push(format!(
        "orbits: {} of {} refined on the GPU; against RK45's shooting (rtol {REFERENCE_RTOL:e}) from their fixed points:",
        seeds.len(),
        lanes.len()
    ));
    let reference = match refine_with(
        &seeds,
        &cfg.sim,
        &Newton::for_precision(false),
        stop,
        &mut rk45_round(REFERENCE_RTOL),
    ) {
        Ok(r) => r,
        Err(e) if e.downcast_ref::<crate::stop::Interrupted>().is_some() => {
            return Err(Failure::Run(e));
        }
        Err(e) => return Ok(vec![format!("the reference's shooting failed: {e:#}")]),
    };
    let mut fails = vec![];
    let (mut wx, mut wmu) = (0.0f64, 0.0f64);
    for ((i, g), r) in which.iter().zip(&reference) {
        let l = &lanes[*i];
        let wn = l.phys.derived().omega_n;
        let st = l.phys.derived().dte_static;
        let what = format!(
            "{} {} rpm {} Pa s",
            l.opt.model.name(),
            l.speeds[0],
            l.phys.viscosity
        );
        if !r.converged {
            lines.push(format!(
                "{what:>32}: period {}, the reference did not converge (|F| {:.1e})",
                g.period, r.residual
            ));
            fails.push(format!("{what}: the reference's orbit did not converge"));
            continue;
        }
        let dx = (g.dte - st - r.x[0])
            .abs()
            .hypot((g.rate - r.x[1]).abs() / wn);
        let dmu = (0..2)
            .map(|k| {
                (g.multipliers[k][0] - r.multipliers[k][0])
                    .hypot(g.multipliers[k][1] - r.multipliers[k][1])
            })
            .fold(0.0, f64::max);
        wx = wx.max(dx);
        wmu = wmu.max(dmu);
        let mark = if dx <= ORBIT_X && dmu <= ORBIT_MU {
            ""
        } else {
            " !"
        };
        lines.push(format!(
            "{what:>32}: period {}, |dx| {dx:.2e} m, |dmu| {dmu:.2e} (GPU mu1 {:.4}{:+.4}i, reference {:.4}{:+.4}i){mark}",
            g.period,
            g.multipliers[0][0],
            g.multipliers[0][1],
            r.multipliers[0][0],
            r.multipliers[0][1]
        ));
        if !mark.is_empty() {
            fails.push(format!("{what}: orbit |dx| {dx:.2e} m, |dmu| {dmu:.2e}"));
        }
    }
    lines.push(format!(
        "orbits: worst |dx| {wx:.2e} m (tolerance {ORBIT_X:.0e}), |dmu| {wmu:.2e} (tolerance {ORBIT_MU})"
    ));
    Ok(fails)
}
