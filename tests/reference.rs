//! The CPU RK4 path against the 72 operating points of
//! `tests/data/reference_points.json`, computed by an independent f64
//! implementation of MODEL.md (RK4, dt = 1e-5 s, the point's substeps, start
//! from static equilibrium with ψ = 0, discard 1e5, average 2e4).

use gearlube_gpu::model::*;
use gearlube_gpu::observe::moments::STATUS_OK;
use gearlube_gpu::solver::*;
use gearlube_gpu::stepping::ContactEvents;
use gearlube_gpu::stepping::sample_locked::Rk4;
use rayon::prelude::*;
use serde_json::Value;

const DT: f64 = 1e-5;

struct Point {
    index: usize,
    model: Model,
    profile: ContactProfile,
    viscosity: f64,
    rpm: f64,
    substeps: u32,
    want: Value,
}

fn load() -> Vec<Point> {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/reference_points.json"
    );
    let d: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    d["points"]
        .as_array()
        .unwrap()
        .iter()
        .enumerate()
        .map(|(index, pt)| Point {
            index,
            model: Model::parse(pt["model"].as_str().unwrap()).unwrap(),
            profile: match pt["contact_profile"].as_str().unwrap() {
                "exact" => ContactProfile::Exact,
                "fourier30" => ContactProfile::Fourier30,
                other => panic!("unknown contact_profile {other}"),
            },
            viscosity: pt["viscosity"].as_f64().unwrap(),
            rpm: pt["speed_rpm"].as_f64().unwrap(),
            substeps: pt["substeps"].as_u64().unwrap() as u32,
            want: pt.clone(),
        })
        .collect()
}

fn run(pt: &Point) -> Metrics<f64> {
    let phys = Physical {
        viscosity: pt.viscosity,
        ..Default::default()
    };
    let p: Params<f64> = Params::new(
        &phys,
        &Options {
            model: pt.model,
            profile: pt.profile,
            ..Default::default()
        },
    );
    let sp = [Speed::new(pt.rpm, phys.teeth_pinion, DT, pt.substeps)];
    let win = Window {
        discard: 100_000,
        average: 20_000,
    };
    let (m, _) = run_lane(
        &p,
        &sp,
        win,
        &mut Rk4::new(DT, pt.substeps, ContactEvents::Stepped),
        Start::default(),
        |_| {},
    );
    m[0]
}

/// (name, how it is compared, tolerance). Both sides are f64 RK4 with the
/// same substeps from the same start, so what separates them is arithmetic:
/// the phase's 2^-32 resolution at the stages (the mesh phase here is a
/// 64-bit fixed-point fraction of a cycle, `Speed`, that never drifts from
/// the sample clock) and the order of the operations. Each tolerance is
/// ~10x the worst measured [in brackets] over the 72 points; the brief's
/// looser bounds (1e-5 for RDTE, 2e-3 for ODTE) are what RK4 itself is good
/// for against an accurate solver, not what one RK4 owes another.
/// - rdte, dte_mean: means of DTE ≈ 205 um [3.6e-8, 4.0e-8]. (With a 32-bit
///   phase, whose increment was rounded, the frequency was off by up to
///   0.5/increment and this was 9.4e-7 at 1217 rpm.)
/// - odte: RMS of sample differences (~0.5 um), which carries RK4's
///   first-order error at the jumps, so it is the most sensitive to any
///   detail of where a jump falls [7.2e-6; 2.7e-4 with the 32-bit phase].
/// - dte_std: RMS of the ~3 um motion about the mean [6.3e-6].
/// - dte_min, dte_max: single samples at the extremes of the motion, in
///   metres [1.7e-11 m, fourier30 MWF 4217 rpm, 10 substeps; dte_max
///   identical to 2e-17]; 2e-10 m for both, the extreme falling on another
///   sample is ~1e-8.
/// - separated_fraction: a count, so a difference is a whole sample (1/20000)
///   or nothing [identical everywhere]: one sample.
/// - max_fen, max_fhn: peaks [1.6e-5, 3.0e-12]; F_en's peak sits right after
///   a stiffness switch, where the phase's resolution matters most. A zero
///   reference (no film, or no separation) must be reproduced as exactly
///   zero.
#[derive(Clone, Copy)]
enum Cmp {
    Rel(f64),
    Abs(f64),
    Peak(f64),
}

const CHECKS: [(&str, Cmp); 9] = [
    ("rdte", Cmp::Rel(4e-7)),
    ("odte", Cmp::Rel(7e-5)),
    ("dte_mean", Cmp::Rel(4e-7)),
    ("dte_std", Cmp::Rel(6e-5)),
    ("dte_min", Cmp::Abs(2e-10)),
    ("dte_max", Cmp::Abs(2e-10)),
    ("separated_fraction", Cmp::Abs(1.5 / 20000.0)),
    ("max_fen", Cmp::Peak(2e-4)),
    ("max_fhn", Cmp::Peak(3e-11)),
];

/// A metric of the table above by name.
fn get(m: &Metrics<f64>, name: &str) -> f64 {
    m.get(name).expect("a metric name")
}

#[test]
fn reference_points() {
    let points = load();
    assert_eq!(points.len(), 72, "the data file should hold 72 points");
    let t0 = std::time::Instant::now();
    let results: Vec<(&Point, Metrics<f64>)> = points.par_iter().map(|pt| (pt, run(pt))).collect();
    eprintln!("72 points in {:.1} s", t0.elapsed().as_secs_f64());

    let mut worst = [0.0f64; CHECKS.len()];
    let mut fails = vec![];
    for (pt, m) in &results {
        let tag = format!(
            "#{:2} {:?} {} η={} {} rpm ns={}",
            pt.index,
            pt.profile,
            pt.model.name(),
            pt.viscosity,
            pt.rpm,
            pt.substeps
        );
        if m.status != STATUS_OK {
            fails.push(format!("{tag}: status {}", m.status));
            continue;
        }
        let mut line = tag.clone();
        for (k, &(name, cmp)) in CHECKS.iter().enumerate() {
            let got = get(m, name);
            let want = pt.want[name].as_f64().unwrap();
            let (err, tol) = match cmp {
                Cmp::Rel(t) => ((got - want).abs() / want.abs(), t),
                Cmp::Abs(t) => ((got - want).abs(), t),
                Cmp::Peak(t) => {
                    if want == 0.0 {
                        // must be exactly zero too: anything else is a force
                        // where the model has none
                        (if got == 0.0 { 0.0 } else { f64::INFINITY }, t)
                    } else {
                        ((got - want).abs() / want.abs(), t)
                    }
                }
            };
            worst[k] = worst[k].max(err);
            line += &format!(" {name} {err:.1e}");
            if err.is_nan() || err > tol {
                fails.push(format!(
                    "{tag}: {name} = {got:e}, reference {want:e}, error {err:e} > {tol:e}"
                ));
            }
        }
        eprintln!("{line}");
    }
    let summary: Vec<String> = CHECKS
        .iter()
        .zip(worst)
        .map(|((name, cmp), w)| {
            let tol = match cmp {
                Cmp::Rel(t) | Cmp::Abs(t) | Cmp::Peak(t) => *t,
            };
            format!("{name} {w:.2e} (tol {tol:.0e})")
        })
        .collect();
    eprintln!("worst: {}", summary.join(", "));
    assert!(
        fails.is_empty(),
        "{} failures:\n{}",
        fails.len(),
        fails.join("\n")
    );
}
