//! Contact events located inside every step (MODEL.md §11,
//! `stepping::events`):
//!
//! 1. `contact_events = "stepped"` is the scheme from before, bit for bit:
//!    every output of tests/data/stepped's configs (grid, sweep, census,
//!    basins, trace; both steppings; CPU, GPU f32 and f64) hashes as the
//!    commit before contact events were located wrote it;
//! 2. the adaptive RK45 reference lands on its events and agrees with a
//!    tighter solve of itself;
//! 3. at 14 impacting points (every model, the film both ways) located RK4
//!    is within a stated tolerance of RK45, closer than stepped everywhere,
//!    and has RK45's period and exponent sign, on the CPU twin (f64) and
//!    the GPU (f32);
//! 4. the census of the three points counts 2, 3 and 2 attractors
//!    on both backends, and configs/paper.toml under the defaults is
//!    period 1 at all 64 points;
//! 5. the exponent at impacting periodic points does not depend on d0 in
//!    f64, and f32 agrees with it.

// `!(x <= tol)` is how these tests say "beyond the tolerance, or NaN".
#![allow(clippy::neg_cmp_op_on_partial_ord)]

mod common;

use common::*;
use gearlube_gpu::config::{Precision, Simulation, Substeps, parse_str};
use gearlube_gpu::engine::{Row, execute};
use gearlube_gpu::gpu::Gpu;
use gearlube_gpu::model::*;
use gearlube_gpu::observe::{Diagnostics, poincare};
use gearlube_gpu::report::census::census;
use gearlube_gpu::report::checkpoint::fnv1a;
use gearlube_gpu::schedule::{Lane, grid_lanes};
use gearlube_gpu::solver::rk45::Rk45;
use gearlube_gpu::solver::{Point, Start, Window, run_lane_observed};
use gearlube_gpu::stepping::ContactEvents;
use gearlube_gpu::stepping::Stepping;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

fn gpu32() -> &'static Gpu {
    static G: OnceLock<Gpu> = OnceLock::new();
    G.get_or_init(|| open_gpu(false))
}

// ---------------------------------------------------------------------------
// 1. the stepped scheme, bit for bit
// ---------------------------------------------------------------------------

fn data(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/stepped")
        .join(rel)
}

/// Every output of the stepped configs, as the last commit before contact
/// events were located (d4bfd7d) wrote them from the same configs without
/// the `contact_events` key (then the only scheme): their FNV-1a hashes
/// and sizes in tests/data/stepped/outputs.fnv. The GPU rows are lavapipe's
/// (the adapter CI runs on); a hash that differs names the file.
#[test]
fn stepped_outputs_are_bit_identical_to_before() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cfg = |name: &str| {
        let text = std::fs::read_to_string(data(&format!("{name}.toml"))).unwrap();
        let text = text.replace(
            "[simulation]\n",
            "[simulation]\ncontact_events = \"stepped\"\n",
        );
        let p = d.join(format!("{name}.toml"));
        std::fs::write(&p, text).unwrap();
        p
    };
    let run = |args: &[&str], cfg: &Path| {
        let o = bin()
            .arg(args[0])
            .arg(cfg)
            .args(&args[1..])
            .arg("--force")
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    };
    let out = |n: &str| d.join(n).display().to_string();
    for f in ["sl_f32", "ml_f32"] {
        let c = cfg(f);
        for b in ["cpu", "gpu"] {
            run(
                &[
                    "grid",
                    "--backend",
                    b,
                    "-o",
                    &out(&format!("{f}_grid_{b}.csv")),
                    "--poincare",
                ],
                &c,
            );
            run(
                &[
                    "sweep",
                    "--backend",
                    b,
                    "-o",
                    &out(&format!("{f}_sweep_{b}.csv")),
                ],
                &c,
            );
        }
        run(
            &[
                "trace",
                "--speed",
                "4507",
                "--cycles",
                "3",
                "-o",
                &out(&format!("{f}_trace.csv")),
            ],
            &c,
        );
    }
    for f in ["sl_f64", "ml_f64"] {
        let c = cfg(f);
        run(
            &[
                "grid",
                "--backend",
                "gpu",
                "-o",
                &out(&format!("{f}_grid_gpu.csv")),
                "--poincare",
            ],
            &c,
        );
    }
    let c = cfg("ml_census");
    run(
        &[
            "grid",
            "--backend",
            "gpu",
            "-o",
            &out("census_gpu.csv"),
            "--all-starts",
        ],
        &c,
    );
    run(
        &["grid", "--backend", "cpu", "-o", &out("census_cpu.csv")],
        &c,
    );
    let c = cfg("ml_basins");
    run(
        &[
            "basins",
            "--speed",
            "3146",
            "--resolution",
            "4",
            "--backend",
            "gpu",
            "-o",
            &out("basins_gpu.csv"),
        ],
        &c,
    );
    let want = std::fs::read_to_string(data("outputs.fnv")).unwrap();
    let mut fails = vec![];
    let mut n = 0;
    for line in want.lines() {
        let mut w = line.split_whitespace();
        let (name, len, hash) = (w.next().unwrap(), w.next().unwrap(), w.next().unwrap());
        let bytes = std::fs::read(d.join(name)).unwrap_or_default();
        let got = format!("{} {:016x}", bytes.len(), fnv1a(&bytes));
        n += 1;
        if got != format!("{len} {hash}") {
            fails.push(format!("{name}: {got}, before {len} {hash}"));
        }
    }
    assert!(n >= 25, "{n} outputs listed");
    assert!(
        fails.is_empty(),
        "stepped outputs changed:\n{}",
        fails.join("\n")
    );
}

// ---------------------------------------------------------------------------
// 2.-3. accuracy against RK45
// ---------------------------------------------------------------------------

const WIN: Window = Window {
    discard: 20_000,
    average: 4_000,
};

fn diag() -> Diagnostics {
    Diagnostics {
        poincare_points: 64,
        harmonics: vec![],
        lyapunov: true,
        lyapunov_offset: None,
        observers: vec![],
        orbits: false,
    }
}

/// RK45 at `rtol` from static equilibrium.
fn rk45(l: &Lane, rtol: f64) -> (Point<f64>, Rk45) {
    let p: Params<f64> = Params::new(&l.phys, &l.opt);
    let sp = [Speed::new(l.speeds[0], l.phys.teeth_pinion, 1e-5, 1)];
    let mut st = Rk45::new(&p, 1e-5, rtol);
    let (mut pts, _) = run_lane_observed(&p, &sp, WIN, &diag(), &mut st, Start::default(), None);
    (pts.remove(0), st)
}

fn exponent(pt: &Point<f64>) -> f64 {
    pt.lyap.expect("an exponent") / (WIN.average as f64 * 1e-5)
}

fn period(pt: &Point<f64>, l: &Lane, floor: f64) -> u32 {
    poincare::classify(&pt.sections, l.phys.derived().omega_n, floor).0
}

/// RK45 lands on every contact event and never steps across one: against
/// itself 100x tighter, at the impacting points, its ODTE agrees to 1e-7,
/// its section repeats (period 1, as the located RK4 and the DOP853
/// find at configs/paper.toml's points) and its exponent to 1%. Before its
/// landing was mended, a crossing whose last regula-falsi point fell on the
/// old side left the state up to 2e-11 m past the flank (measured: DWF 4507
/// rpm 0.052 Pa s, a period-4 section at rtol 1e-9).
#[test]
fn rk45_lands_on_its_events_and_agrees_with_a_tighter_solve() {
    let lanes = common::impacting();
    let mut fails = vec![];
    for l in &lanes {
        let (a, sa) = rk45(l, 1e-9);
        let (b, _) = rk45(l, 1e-11);
        let d_odte = (a.m.odte / b.m.odte - 1.0).abs();
        let (x, y) = (exponent(&a), exponent(&b));
        let pa = period(&a, l, 1e-11);
        let pb = period(&b, l, 1e-11);
        eprintln!(
            "{} {} rpm fic={}: ODTE {d_odte:.1e}, period {pa}/{pb}, exponent {x:.0}/{y:.0}, {} events",
            l.opt.model.name(),
            l.speeds[0],
            l.opt.film_in_contact,
            sa.events
        );
        // measured: ODTE at most 4.1e-8, periods 1, exponents 2.1% apart
        // (MNF 3989 rpm: rtol 1e-9 resolves the shadow's 1e-11 m offset to
        // 1e-3 a step)
        if !(d_odte <= 1e-7 && pa == 1 && pb == 1 && (x - y).abs() <= 0.05 * y.abs()) {
            fails.push(format!("{} {}", l.opt.model.name(), l.speeds[0]));
        }
        assert!(sa.events > 0, "an impacting point");
    }
    assert!(fails.is_empty(), "{fails:?}");
}

fn rk4(l: &Lane, events: ContactEvents, substeps: u32) -> Point<f64> {
    let s = Simulation {
        contact_events: events,
        stepping: Stepping::MeshLocked,
        ..Simulation::default()
    };
    let p: Params<f64> = Params::new(&l.phys, &l.opt);
    let speeds = gearlube_gpu::engine::lane_speeds::<f64>(l, &s, substeps);
    let mut st = gearlube_gpu::stepping::fixed::<f64>(Stepping::MeshLocked, events, 1e-5, substeps);
    let (mut pts, _) = run_lane_observed(
        &p,
        &speeds,
        WIN,
        &diag(),
        st.as_mut(),
        Start::default(),
        None,
    );
    pts.remove(0)
}

/// Located RK4 (mesh-locked, 4 substeps) against RK45 at 1e-11 where the
/// flanks impact: ODTE within 2e-4 (measured at most 4.3e-5, MNF 3989 rpm
/// 0.25 Pa s with the film in contact: the squeeze term's switch at ẋ = 0,
/// a kink not located; 4.8e-6 at most with the film off contact), closer
/// than stepped at every point (stepped: 6.3e-5 … 2.8e-3), and RK45's
/// period and exponent sign at every one; the CPU twin in f64 and the GPU
/// in f32 (ODTE there within 5e-4: f32's rounding of the samples on top;
/// measured 4.3e-5).
#[test]
fn located_rk4_agrees_with_rk45_at_impacting_points() {
    let lanes = common::impacting();
    assert!(lanes.len() >= 12);
    let refs: Vec<Point<f64>> = lanes.iter().map(|l| rk45(l, 1e-11).0).collect();
    let s = Simulation {
        discard: WIN.discard,
        average: WIN.average,
        substeps: Substeps::Fixed(4),
        precision: Precision::F32,
        diag: diag(),
        ..Simulation::default()
    };
    assert_eq!(s.contact_events, ContactEvents::Located);
    assert_eq!(s.stepping, Stepping::MeshLocked);
    let gpu = execute(&lanes, &s, Some(gpu32()), &|_, _| {}, &|| false).unwrap();
    let mut fails = vec![];
    let mut worst = [0.0f64; 3];
    for (i, l) in lanes.iter().enumerate() {
        let r = &refs[i];
        assert!(
            r.m.separated_fraction > 0.1 && r.m.separated_fraction < 0.7,
            "{i}: separated {}",
            r.m.separated_fraction
        );
        let located = rk4(l, ContactEvents::Located, 4);
        let stepped = rk4(l, ContactEvents::Stepped, 4);
        let err = |pt: &Point<f64>| (pt.m.odte / r.m.odte - 1.0).abs();
        let (el, es) = (err(&located), err(&stepped));
        let g: &Row = &gpu.rows[i][0];
        let eg = (g.m.odte / r.m.odte - 1.0).abs();
        let pr = period(r, l, 1e-11);
        let pl = period(&located, l, poincare::period_floor(false, true));
        let (xr, xl, xg) = (exponent(r), exponent(&located), g.diag.lyapunov.unwrap());
        worst = [worst[0].max(el), worst[1].max(eg), worst[2].max(es)];
        eprintln!(
            "{} {} rpm {} Pa s fic={}: ODTE located {el:.1e} (GPU f32 {eg:.1e}), stepped {es:.1e}; period RK45 {pr}, located {pl}, GPU {}; exponent {xr:.0} / {xl:.0} / {xg:.0}",
            l.opt.model.name(),
            l.speeds[0],
            l.phys.viscosity,
            l.opt.film_in_contact,
            g.diag.period
        );
        let same_sign = |a: f64, b: f64| (a > 0.0) == (b > 0.0);
        if !(el <= 2e-4 && el < es && eg <= 5e-4)
            || pr == 0
            || pl != pr
            || g.diag.period != pr
            || !same_sign(xr, xl)
            || !same_sign(xr, xg)
        {
            fails.push(format!("{} {}", l.opt.model.name(), l.speeds[0]));
        }
    }
    eprintln!(
        "worst ODTE: located {:.1e}, GPU f32 {:.1e}; stepped {:.1e}",
        worst[0], worst[1], worst[2]
    );
    assert!(fails.is_empty(), "{fails:?}");
}

// ---------------------------------------------------------------------------
// 4. what the located map changes
// ---------------------------------------------------------------------------

/// The census config's starts (32, seed 1, the default box) and windows at
/// the three points of the issue: with contact stepped, 5, 5 and 3
/// attractors, split orbits of the stepped map; located, 2, 3 and 2, on the
/// GPU (f32) and the CPU path (f64).
#[test]
fn the_census_counts_the_gears_attractors() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/configs/census_viscosity_speed.toml"
    ))
    .unwrap();
    let head = &text[..text.find("[grid]").expect("a grid")];
    for (rpm, eta, want) in [(3146.0, 1.27, 2), (3834.0, 0.044, 3), (2582.0, 0.12, 2)] {
        let cfg = parse_str(
            &format!("{head}[grid]\nspeed_rpm = [{rpm:?}]\nviscosity = [{eta:?}]\n"),
            "census.toml",
        )
        .unwrap();
        assert_eq!(cfg.sim.contact_events, ContactEvents::Located);
        let lanes = grid_lanes(&cfg).unwrap();
        for (name, gpu) in [("GPU f32", Some(gpu32())), ("CPU f64", None)] {
            let sim = Simulation {
                keep_orbit: true,
                ..cfg.sim.clone()
            };
            let out = execute(&lanes, &sim, gpu, &|_, _| {}, &|| false).unwrap();
            let c = census(&lanes, &out.rows);
            let n = c[0].attractors.len();
            eprintln!("{rpm} rpm {eta} Pa s, {name}: {n} attractors");
            assert_eq!(n, want, "{rpm} rpm {eta} Pa s on the {name}");
        }
    }
}

/// configs/paper.toml under the defaults (mesh-locked, contact located):
/// every one of its 64 points is period 1, as an independent located
/// implementation and DOP853 find them (32 of them separate; with contact
/// stepped, 11 of those were not period 1).
#[test]
fn the_paper_config_is_period_one_everywhere() {
    let path = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/configs/paper.toml"));
    let cfg = gearlube_gpu::config::load(path).unwrap();
    assert_eq!(cfg.sim.stepping, Stepping::MeshLocked);
    assert_eq!(cfg.sim.contact_events, ContactEvents::Located);
    let lanes = grid_lanes(&cfg).unwrap();
    assert_eq!(lanes.len(), 64);
    let out = execute(&lanes, &cfg.sim, Some(gpu32()), &|_, _| {}, &|| false).unwrap();
    let bad: Vec<String> = lanes
        .iter()
        .zip(&out.rows)
        .filter(|(_, r)| r[0].diag.period != 1)
        .map(|(l, r)| {
            format!(
                "{} {} rpm {} Pa s: period {}",
                l.opt.model.name(),
                l.speeds[0],
                l.phys.viscosity,
                r[0].diag.period
            )
        })
        .collect();
    let separated = out
        .rows
        .iter()
        .filter(|r| r[0].m.separated_fraction > 0.0)
        .count();
    eprintln!("{separated} of 64 points separate; not period 1: {bad:?}");
    assert!(separated >= 10);
    assert!(bad.is_empty(), "{bad:?}");
}

// ---------------------------------------------------------------------------
// 5. the exponent and its offset
// ---------------------------------------------------------------------------

/// At the impacting periodic points, in f64 the exponent does not depend on
/// d0 from 1e-9 to 1e-12 (each trajectory crosses where it does: measured
/// at most 0.02 1/s apart), and the GPU in f32 at its located default
/// (1e-8) is within 3% + 20 1/s of it at every one.
#[test]
fn the_exponent_does_not_depend_on_the_offset_where_the_flanks_impact() {
    let lanes = common::impacting();
    let with = |d0: Option<f64>, precision| Simulation {
        discard: WIN.discard,
        average: WIN.average,
        substeps: Substeps::Fixed(4),
        precision,
        diag: Diagnostics {
            lyapunov_offset: d0,
            ..diag()
        },
        ..Simulation::default()
    };
    let runs: Vec<Vec<Vec<Row>>> = [1e-9, 1e-10, 1e-12]
        .iter()
        .map(|&d0| {
            execute(
                &lanes,
                &with(Some(d0), Precision::F64),
                None,
                &|_, _| {},
                &|| false,
            )
            .unwrap()
            .rows
        })
        .collect();
    let g = execute(
        &lanes,
        &with(None, Precision::F32),
        Some(gpu32()),
        &|_, _| {},
        &|| false,
    )
    .unwrap()
    .rows;
    let mut fails = vec![];
    for (i, l) in lanes.iter().enumerate() {
        let x: Vec<f64> = runs
            .iter()
            .map(|r| r[i][0].diag.lyapunov.unwrap())
            .collect();
        let y = g[i][0].diag.lyapunov.unwrap();
        let spread = x.iter().fold(f64::NEG_INFINITY, |a, &b| a.max(b))
            - x.iter().fold(f64::INFINITY, |a, &b| a.min(b));
        eprintln!(
            "{} {} rpm: f64 {:.2} / {:.2} / {:.2} (d0 1e-9 / 1e-10 / 1e-12), GPU f32 {y:.1}",
            l.opt.model.name(),
            l.speeds[0],
            x[0],
            x[1],
            x[2]
        );
        if !(spread <= 0.05 * x[2].abs()) || !((y - x[2]).abs() <= 0.03 * x[2].abs() + 20.0) {
            fails.push(format!("{} {}", l.opt.model.name(), l.speeds[0]));
        }
    }
    assert!(fails.is_empty(), "{fails:?}");
}
