//! The largest Lyapunov exponent (MODEL.md §10, `observe::lyapunov`) on
//! the CPU twins and the GPU:
//!
//! 1. in permanent contact away from parametric resonance it is −c/(2 m_e),
//!    on both backends and both steppings, and two shadows orthogonalised
//!    at every cycle start give two exponents that sum to the Jacobian's
//!    trace −c/m_e;
//! 2. GPU f32 agrees with CPU f64 on periodic points (tightly in contact,
//!    statistically where the flanks separate), the GPU is its CPU twin,
//!    and no chunk size changes it;
//! 3. on the separated branch of a down sweep, chaotic, it is positive on
//!    both backends and their means agree.

// `!(x <= tol)` is how these tests say "beyond the tolerance, or NaN".
#![allow(clippy::neg_cmp_op_on_partial_ord)]

mod common;

use common::*;
use gearlube_gpu::config::Direction;
use gearlube_gpu::config::{Precision, Simulation, Substeps};
use gearlube_gpu::engine::{Row, execute};
use gearlube_gpu::gpu::Gpu;
use gearlube_gpu::model::physics::forces;
use gearlube_gpu::model::*;
use gearlube_gpu::observe::Diagnostics;
use gearlube_gpu::observe::lyapunov::{inv_omega_n, motion};
use gearlube_gpu::schedule::Lane;
use gearlube_gpu::stepping::ContactEvents;
use gearlube_gpu::stepping::events::{Traj, region_of};
use gearlube_gpu::stepping::sample_locked::rk4_sample;
use gearlube_gpu::stepping::{Clock, Stepping};
use std::sync::OnceLock;

fn gpu32() -> &'static Gpu {
    static G: OnceLock<Gpu> = OnceLock::new();
    G.get_or_init(|| open_gpu(false))
}

fn gpu64() -> &'static Gpu {
    static G: OnceLock<Gpu> = OnceLock::new();
    G.get_or_init(|| open_gpu(true))
}

fn lane(model: Model, rpm: f64) -> Lane {
    Lane {
        phys: Physical::default(),
        opt: Options {
            model,
            ..Default::default()
        },
        speeds: vec![rpm],
        direction: None,
        ..Default::default()
    }
}

fn sim(stepping: Stepping, precision: Precision) -> Simulation {
    Simulation {
        stepping,
        precision,
        substeps: Substeps::Fixed(1),
        diag: Diagnostics {
            lyapunov: true,
            ..Diagnostics::default()
        },
        ..Default::default()
    }
}

fn run(lanes: &[Lane], s: &Simulation, gpu: Option<&Gpu>) -> Vec<Vec<Row>> {
    execute(lanes, s, gpu, &|_, _| {}, &|| false)
        .expect("run")
        .rows
}

fn exponent(r: &Row) -> f64 {
    assert_eq!(r.status.name(), "ok");
    r.diag.lyapunov.expect("an exponent")
}

/// −c / (2 m_e) of the reference gear (1/s).
fn half_trace() -> f64 {
    let d = Physical::default().derived();
    -d.damping / (2.0 * d.m_e)
}

// ---------------------------------------------------------------------------
// 1. permanent contact
// ---------------------------------------------------------------------------

#[test]
fn in_permanent_contact_the_exponent_is_minus_c_over_2me() {
    // 6011 rpm DNF: 10 samples a cycle, far above the parametric resonances
    // of the mesh stiffness (MODEL.md §1: 3842 Hz natural, 5009 Hz mesh)
    let lanes = vec![lane(Model::DNF, 6011.0)];
    let want = half_trace();
    let mut fails = vec![];
    for stepping in [Stepping::SampleLocked, Stepping::MeshLocked] {
        let runs = [
            ("CPU f64", run(&lanes, &sim(stepping, Precision::F64), None)),
            (
                "GPU f32",
                run(&lanes, &sim(stepping, Precision::F32), Some(gpu32())),
            ),
            (
                "GPU f64",
                run(&lanes, &sim(stepping, Precision::F64), Some(gpu64())),
            ),
        ];
        for (name, rows) in &runs {
            let x = exponent(&rows[0][0]);
            let d = (x - want).abs() / want.abs();
            eprintln!(
                "{} {name}: {x:.3} 1/s against -c/(2 m_e) = {want:.3} ({d:.1e}); motion {}",
                stepping.name(),
                motion(rows[0][0].diag.period, Some(x))
            );
            // measured: 4.1e-4 (sample-locked, all three), 2.1e-4
            // (mesh-locked): the remainder is the stiffness variation's own
            // (small) parametric effect and RK4's; the 1%
            if !(d <= 0.01) {
                fails.push(format!("{} {name}: {x} vs {want}", stepping.name()));
            }
        }
    }
    assert!(fails.is_empty(), "{fails:?}");
}

/// One sample of the paper's stepping (one substep, contact events
/// stepped) from (e, v) with DTE'' a there.
fn sample1(
    p: &Params<f64>,
    sp: &Speed<f64>,
    clock: &mut Clock,
    e: &mut f64,
    v: &mut f64,
    a: &mut f64,
) {
    let mut t = Traj {
        e: *e,
        v: *v,
        a: *a,
        region: region_of(p, *e),
        ..Traj::default()
    };
    let none = &mut |_: f64, _: f64| {};
    rk4_sample(
        p,
        sp,
        1,
        ContactEvents::Stepped,
        clock,
        &mut t,
        None,
        none,
        &mut Default::default(),
    );
    (*e, *v, *a) = (t.e, t.v, t.a);
}

/// Both exponents from two shadows orthonormalised (Gram–Schmidt in the
/// norm of `observe::lyapunov`) at every cycle start, by hand on the CPU
/// stepping function: they sum to the trace of the Jacobian in contact,
/// −c/m_e (the stiffness terms are off the diagonal), and the largest is
/// the engine's exponent.
#[test]
fn two_shadows_give_exponents_that_sum_to_minus_c_over_me() {
    let l = lane(Model::DNF, 6011.0);
    let p: Params<f64> = Params::new(&l.phys, &l.opt);
    let dt = 1e-5;
    let sp = Speed::<f64>::new(6011.0, l.phys.teeth_pinion, dt, 1);
    let (discard, average) = (20_000u32, 20_000u32);
    let mut clock = Clock::at(0);
    let (mut e, mut v) = (0.0f64, 0.0f64);
    let mut a = forces(&p, 0, sp.omega_p, e, v).accel;
    for _ in 0..discard {
        sample1(&p, &sp, &mut clock, &mut e, &mut v, &mut a);
    }
    let w = inv_omega_n(&p);
    let d0 = 1e-11;
    // shadows as (e, v, DTE''), deviations along DTE and along rate / ω_n
    let mut sh = [(e + d0, v, 0.0), (e, v + d0 / w, 0.0)];
    for s in sh.iter_mut() {
        s.2 = forces(&p, clock.psi, sp.omega_p, s.0, s.1).accel;
    }
    let mut sums = [0.0f64; 2];
    // Gram–Schmidt of the deviations, their stretches into the sums, the
    // shadows set back to d0 along the orthonormal directions
    let orthonormalise =
        |sh: &mut [(f64, f64, f64); 2], sums: &mut [f64; 2], e: f64, v: f64, psi: u32| {
            let d: Vec<[f64; 2]> = sh.iter().map(|s| [s.0 - e, (s.1 - v) * w]).collect();
            let n1 = (d[0][0].powi(2) + d[0][1].powi(2)).sqrt();
            let u1 = [d[0][0] / n1, d[0][1] / n1];
            let dot = d[1][0] * u1[0] + d[1][1] * u1[1];
            let q = [d[1][0] - dot * u1[0], d[1][1] - dot * u1[1]];
            let n2 = (q[0].powi(2) + q[1].powi(2)).sqrt();
            let u2 = [q[0] / n2, q[1] / n2];
            sums[0] += (n1 / d0).ln();
            sums[1] += (n2 / d0).ln();
            for (s, u) in sh.iter_mut().zip([u1, u2]) {
                s.0 = e + d0 * u[0];
                s.1 = v + d0 * u[1] / w;
                s.2 = forces(&p, psi, sp.omega_p, s.0, s.1).accel;
            }
        };
    for _ in 0..average {
        let c0 = clock;
        sample1(&p, &sp, &mut clock, &mut e, &mut v, &mut a);
        for s in sh.iter_mut() {
            let mut c = c0;
            sample1(&p, &sp, &mut c, &mut s.0, &mut s.1, &mut s.2);
        }
        if clock.cycles != c0.cycles {
            orthonormalise(&mut sh, &mut sums, e, v, clock.psi);
        }
    }
    orthonormalise(&mut sh, &mut sums, e, v, clock.psi);
    let t = average as f64 * dt;
    let (l1, l2) = (sums[0] / t, sums[1] / t);
    let trace = 2.0 * half_trace();
    let engine = exponent(
        &run(
            std::slice::from_ref(&l),
            &Simulation {
                discard,
                average,
                ..sim(Stepping::SampleLocked, Precision::F64)
            },
            None,
        )[0][0],
    );
    eprintln!(
        "exponents {l1:.3} and {l2:.3} 1/s, sum {:.3} against -c/m_e = {trace:.3}; the engine's {engine:.3}",
        l1 + l2
    );
    // measured: the sum within 2e-6 of −c/m_e (what is left is the
    // truncation of RK4 at 10 steps a cycle), λ1 within 4e-4 of −c/(2 m_e)
    // and 1e-9 of the engine's (d0 1e-11 vs its own default, also 1e-11)
    assert!(
        ((l1 + l2) - trace).abs() <= 0.01 * trace.abs(),
        "{l1} + {l2}"
    );
    assert!((l1 - half_trace()).abs() <= 0.01 * half_trace().abs());
    assert!(
        (l1 - engine).abs() <= 1e-3 * engine.abs(),
        "{l1} vs {engine}"
    );
}

// ---------------------------------------------------------------------------
// 2. GPU against CPU
// ---------------------------------------------------------------------------

/// Points in permanent contact where a cycle is not a whole number of
/// samples, every model, and the lower speeds where a cycle contracts a
/// deviation the most (e^-2.6 at 1000 rpm).
fn contact_points() -> Vec<Lane> {
    let mut v = vec![];
    for m in Model::ALL {
        for rpm in [1000.0, 1217.0, 3011.0, 6011.0] {
            v.push(lane(m, rpm));
        }
    }
    v
}

#[test]
fn gpu_f32_agrees_with_cpu_f64_where_the_flanks_stay_in_contact() {
    let lanes = contact_points();
    let mut fails = vec![];
    let mut worst = 0.0f64;
    // Sample-locked with contact events located is left out: its steps
    // straddle the mesh's time cuts, and at 1217 rpm, where the orbit passes
    // within 23 nm of separation, that first-order error dips it 0.4 nm
    // across each cycle; the located scheme then lets the saturated film
    // act there (exponent -1870 1/s in f64, -1997 in f32) where RK45 and
    // mesh-locked stepping find permanent contact (-2172): README, "The kind
    // of motion".
    let schemes = [
        (Stepping::SampleLocked, ContactEvents::Stepped),
        (Stepping::MeshLocked, ContactEvents::Stepped),
        (Stepping::MeshLocked, ContactEvents::Located),
    ];
    for (stepping, events) in schemes {
        let with = |precision| Simulation {
            contact_events: events,
            ..sim(stepping, precision)
        };
        let c = run(&lanes, &with(Precision::F64), None);
        let g = run(&lanes, &with(Precision::F32), Some(gpu32()));
        for (i, l) in lanes.iter().enumerate() {
            let (x, y) = (exponent(&c[i][0]), exponent(&g[i][0]));
            assert_eq!(c[i][0].m.separated_fraction, 0.0, "in contact");
            // the 3% + 20 1/s; measured at most 0.13% (1000 rpm,
            // mesh-locked: f32 rounding of a deviation contracted to
            // 1e-10 m, 1000x its resolution at d0 = 1e-9)
            let d = (x - y).abs() / (0.03 * x.abs() + 20.0);
            worst = worst.max((x - y).abs() / x.abs());
            eprintln!(
                "{} {} {} {} rpm: CPU f64 {x:.2}, GPU f32 {y:.2}",
                stepping.name(),
                events.name(),
                l.opt.model.name(),
                l.speeds[0]
            );
            if !(d <= 1.0) {
                fails.push(format!(
                    "{} {} {} {}: {x} vs {y}",
                    stepping.name(),
                    events.name(),
                    l.opt.model.name(),
                    l.speeds[0]
                ));
            }
        }
    }
    eprintln!("worst relative difference {worst:.1e}");
    assert!(fails.is_empty(), "{fails:?}");
}

/// A down sweep of MWF at η = 0.25 Pa s (the exact profile, 7000 → 1500
/// rpm, q = 1.02): the separated branch below the jump-up, its periodic
/// orbits and its chaotic stretches.
fn down_sweep() -> Lane {
    let mut speeds = vec![];
    let mut r = 7000.0f64;
    while r >= 1500.0 {
        speeds.push(r);
        r /= 1.02;
    }
    Lane {
        phys: Physical {
            viscosity: 0.25,
            ..Default::default()
        },
        opt: Options {
            model: Model::MWF,
            ..Default::default()
        },
        speeds,
        direction: Some(Direction::Down),
        ..Default::default()
    }
}

fn sweep_sim(stepping: Stepping, precision: Precision) -> Simulation {
    Simulation {
        discard: 20_000,
        average: 4_000,
        ..sim(stepping, precision)
    }
}

#[test]
fn where_the_flanks_separate_gpu_f32_agrees_with_cpu_f64_at_every_periodic_point() {
    let lanes = vec![down_sweep()];
    // both at f32's default offset: the two precisions compared, not two
    // offsets (near a graze the exponent depends on d0 even in f64: 1857
    // rpm converges below 1e-10 only, at -567 1/s, against -554 at 1e-9 and
    // -523 at 1e-8; f32 at 1e-8 gives -517)
    let d0 = Diagnostics::default().offset(true, true);
    let s = Simulation {
        contact_events: ContactEvents::Located,
        diag: Diagnostics {
            lyapunov_offset: Some(d0),
            ..sweep_sim(Stepping::MeshLocked, Precision::F64).diag
        },
        ..sweep_sim(Stepping::MeshLocked, Precision::F64)
    };
    let c = run(&lanes, &s, None);
    let g = run(
        &lanes,
        &Simulation {
            precision: Precision::F32,
            ..s.clone()
        },
        Some(gpu32()),
    );
    let mut n = 0;
    let mut within = 0;
    for (k, (a, b)) in c[0].iter().zip(&g[0]).enumerate() {
        // the same periodic orbit on both, the flanks apart part of a cycle
        if a.diag.period == 0 || a.diag.period != b.diag.period || a.m.separated_fraction == 0.0 {
            continue;
        }
        let (x, y) = (exponent(a), exponent(b));
        n += 1;
        let ok = (x - y).abs() <= 0.03 * x.abs() + 20.0;
        if !ok {
            eprintln!(
                "  {:.0} rpm: CPU f64 {x:.1} (period {}, ODTE {:e}), GPU f32 {y:.1} (ODTE {:e})",
                lanes[0].speeds[k], a.diag.period, a.m.odte, b.m.odte
            );
        }
        within += ok as usize;
    }
    eprintln!("{within} of {n} periodic separated points within 3% + 20 1/s");
    // With contact stepped, a fixed step whose stages straddle the contact
    // threshold differently for the instance and its shadow moved them
    // apart by far more than d0 (a discrete jump where the flow has a
    // saltation), at a rate proportional to d0: 46 of 48 agreed (f32 d0 =
    // 1e-9; 1e-8: 75%). Located, each finds its own crossings, and every
    // periodic separated point agrees (measured: 59 of 59).
    assert!(n >= 20, "only {n} periodic separated points");
    assert_eq!(within, n, "{within} of {n}");
}

/// With contact stepped across (the scheme before contact events were
/// located), the separated branch of the down sweep looks chaotic: what
/// the stepped map does, not what the gear does (the next test).
#[test]
fn the_separated_branch_of_a_down_sweep_is_chaotic_when_contact_is_stepped() {
    let lanes = vec![down_sweep()];
    for stepping in [Stepping::SampleLocked, Stepping::MeshLocked] {
        let stepped = |precision| Simulation {
            contact_events: ContactEvents::Stepped,
            ..sweep_sim(stepping, precision)
        };
        let c = run(&lanes, &stepped(Precision::F64), None);
        let g = run(&lanes, &stepped(Precision::F32), Some(gpu32()));
        // where a sweep falls off the branch depends on transients (a few
        // grid speeds apart between the backends), and the branch holds
        // periodic windows: the eight neighbouring speeds at which both are
        // on it (separated most of the time) with the most chaotic points
        // on the CPU (the lowest such window)
        let on: Vec<usize> = (0..c[0].len())
            .filter(|&k| c[0][k].m.separated_fraction > 0.5 && g[0][k].m.separated_fraction > 0.5)
            .collect();
        assert!(
            on.len() >= 8,
            "{stepping:?}: {} speeds on the branch",
            on.len()
        );
        let chaotic = |k: usize| motion(c[0][k].diag.period, c[0][k].diag.lyapunov) == "chaotic";
        let best = (0..=on.len() - 8)
            .rev()
            .max_by_key(|&i| on[i..i + 8].iter().filter(|&&k| chaotic(k)).count())
            .expect("a window");
        let pick = &on[best..best + 8];
        let mean = |r: &Vec<Row>| pick.iter().map(|&k| exponent(&r[k])).sum::<f64>() / 8.0;
        let (mc, mg) = (mean(&c[0]), mean(&g[0]));
        for &k in pick {
            eprintln!(
                "{} {:.0} rpm: CPU f64 {:.0} ({}), GPU f32 {:.0} ({})",
                stepping.name(),
                lanes[0].speeds[k],
                exponent(&c[0][k]),
                motion(c[0][k].diag.period, c[0][k].diag.lyapunov),
                exponent(&g[0][k]),
                motion(g[0][k].diag.period, g[0][k].diag.lyapunov)
            );
        }
        eprintln!(
            "{}: mean CPU f64 {mc:.0}, GPU f32 {mg:.0} 1/s",
            stepping.name()
        );
        assert!(mc > 0.0 && mg > 0.0, "{stepping:?}: {mc} {mg}");
        // Sample-locked, the branch is chaotic throughout (the jitter acts
        // like noise): measured means 283 / 255 1/s, within 30%. Mesh-locked,
        // it is a mixture of periodic windows and chaotic stretches from one
        // speed to the next, and the two backends, their states a few
        // transients apart, land on different attractors at some speeds
        // (1857 rpm: period 2 on the CPU, chaotic on the GPU): measured means
        // 150 / 306 1/s, both positive; agreement of the means is not a
        // property of that branch.
        if stepping == Stepping::SampleLocked {
            assert!((mc - mg).abs() <= 0.3 * mc.abs(), "{mc} vs {mg}");
        }
    }
}

/// Located in f64, no contraction moves a crossing: the GPU's Σ ln is the
/// CPU twin's but for the f32 log both take it through (5.5e-8 measured on
/// tests/data/stepped's grid; ~20x).
#[test]
fn the_located_exponent_is_its_cpu_twin_in_f64() {
    let mut lanes = vec![lane(Model::DNF, 2011.0), lane(Model::MWF, 4517.0)];
    let mut sweep = lane(Model::MWF, 4217.0);
    sweep.speeds = vec![4217.0, 4391.0, 2011.0];
    lanes.push(sweep);
    for stepping in [Stepping::SampleLocked, Stepping::MeshLocked] {
        let s = Simulation {
            discard: 3000,
            average: 2000,
            substeps: Substeps::Fixed(2),
            contact_events: ContactEvents::Located,
            ..sim(stepping, Precision::F64)
        };
        let g = gpu_batch::<f64>(gpu64(), &lanes, &s, 0);
        let mut row = 0;
        for l in &lanes {
            let pts = cpu_twin::<f64>(l, &s, 2);
            for pt in pts {
                let (x, y) = (pt.lyap.expect("a sum"), g.lyap[row]);
                let d = (x - y).abs() / x.abs().max(1.0);
                eprintln!("{stepping:?} row {row}: CPU f64 {x}, GPU f64 {y}: {d:.1e}");
                assert!(d <= 1e-6, "{stepping:?} row {row}: {x} vs {y}");
                row += 1;
            }
        }
    }
}

/// With contact located, the same branch is periodic and contracting at
/// every speed where the flanks are apart more than half the time, on both
/// backends (measured: 60 rows, −400 … −1050 1/s, all period 1 in f64; in
/// f32 a few low-speed rows, whose orbits contract slowest, show periods of
/// 2–9 at the f32 floor: all periodic). It also holds down to the sweep's
/// end (1500 rpm): with contact stepped the sweep falls off it near 1900.
#[test]
fn with_contact_located_the_separated_branch_is_periodic_and_contracting() {
    let lanes = vec![down_sweep()];
    let located = |precision| Simulation {
        contact_events: ContactEvents::Located,
        ..sweep_sim(Stepping::MeshLocked, precision)
    };
    for (name, rows) in [
        ("CPU f64", run(&lanes, &located(Precision::F64), None)),
        (
            "GPU f32",
            run(&lanes, &located(Precision::F32), Some(gpu32())),
        ),
    ] {
        let on: Vec<&Row> = rows[0]
            .iter()
            .filter(|r| r.m.separated_fraction > 0.5)
            .collect();
        let worst = on
            .iter()
            .map(|r| exponent(r))
            .fold(f64::NEG_INFINITY, f64::max);
        let lowest = lanes[0]
            .speeds
            .iter()
            .zip(&rows[0])
            .filter(|(_, r)| r.m.separated_fraction > 0.5)
            .map(|(s, _)| *s)
            .fold(f64::INFINITY, f64::min);
        eprintln!(
            "{name}: {} rows on the branch down to {lowest:.0} rpm, largest exponent {worst:.0} 1/s",
            on.len()
        );
        assert!(on.len() >= 40, "{name}: {} rows on the branch", on.len());
        assert!(lowest < 1600.0, "{name}: the branch ends at {lowest} rpm");
        for r in &on {
            assert!(
                r.diag.period > 0 && exponent(r) < -100.0,
                "{name}: period {}, exponent {}",
                r.diag.period,
                exponent(r)
            );
        }
    }
}

#[test]
fn the_gpu_is_its_cpu_twin_and_chunks_do_not_change_the_exponent() {
    // sweep lanes (a speed change inside a segment), friction's cuts,
    // fourier30's, separation, 2 substeps
    let mut lanes = vec![lane(Model::DNF, 1217.0), lane(Model::MWF, 4517.0)];
    let mut f = lane(Model::MWF, 3011.0);
    f.opt.profile = ContactProfile::Fourier30;
    lanes.push(f);
    let mut sweep = lane(Model::MWF, 4217.0);
    sweep.speeds = vec![4217.0, 4391.0, 2011.0];
    lanes.push(sweep);
    let schemes = [
        (Stepping::SampleLocked, ContactEvents::Stepped),
        (Stepping::MeshLocked, ContactEvents::Stepped),
        (Stepping::SampleLocked, ContactEvents::Located),
        (Stepping::MeshLocked, ContactEvents::Located),
    ];
    for (stepping, events) in schemes {
        let s = Simulation {
            discard: 3000,
            average: 2000,
            substeps: Substeps::Fixed(2),
            contact_events: events,
            ..sim(stepping, Precision::F32)
        };
        let big = gpu_batch::<f32>(gpu32(), &lanes, &s, 0);
        for c in [1u32, 333] {
            let r = gpu_batch::<f32>(gpu32(), &lanes, &s, c);
            assert!(
                r.lyap == big.lyap && r.metrics == big.metrics,
                "{stepping:?} chunk {c}: {:?} vs {:?}",
                r.lyap,
                big.lyap
            );
        }
        let mut row = 0;
        let mut worst = 0.0f64;
        for l in &lanes {
            let pts = cpu_twin::<f32>(l, &s, 2);
            for pt in pts {
                let (x, y) = (pt.lyap.expect("a sum") as f64, big.lyap[row] as f64);
                let d = (x - y).abs() / x.abs().max(1.0);
                worst = worst.max(d);
                eprintln!(
                    "{stepping:?} {} row {row}: CPU f32 twin {x}, GPU {y} (Σ ln)",
                    events.name()
                );
                // the twin's operations, but llvmpipe contracts some a*b + c
                // into FMAs and its log is not Rust's: measured 1.1e-7
                // (sample-locked) and 8.8e-8 (mesh-locked) relative, 1 ulp
                // of the sum; ~10x. Located, those last bits move the
                // crossings the instance and its shadow find on their f32
                // Hermites by some phase units now and then, and the sum
                // sees every such shift of δ (a crossing's time resolved to
                // ~1e-12 s in f32, δ/v ~ 1e-8 s between the two): measured
                // 7e-4 at MWF 4517 rpm, 6.5e-3 on the sweep lane's 2011 rpm
                // (a transient after 4391 rpm: 3000 samples of discard), both
                // sample-locked; ~3x, inside the 3% the exponent is checked
                // to against f64 (tests/events.rs). In f64 the two sides
                // find the same crossings: `..._in_f64` below.
                let tol = match events {
                    ContactEvents::Stepped => 1e-6,
                    ContactEvents::Located => 2e-2,
                };
                assert!(
                    d <= tol,
                    "{stepping:?} {} row {row}: {x} vs {y}",
                    events.name()
                );
                row += 1;
            }
        }
        eprintln!(
            "{stepping:?} {}: chunks 1, 333 and the largest alike; worst twin difference {worst:.1e}",
            events.name()
        );
    }
}
