//! The crossing search of the located contact events (MODEL.md §11,
//! `stepping::events`) on given steps, the CPU twin and the GPU kernel
//! side by side (the `crossing_probe` entry point), and what it decides
//! for a run:
//!
//! 1. a re-exit through the bound just crossed — a leg that starts on the
//!    bound (or a rounding beyond it, as a redo leaves it), goes in and
//!    comes out by the same bound within the step — is found where it is,
//!    not at the leg's start;
//! 2. a crossing approached while decelerating into the bound, and any
//!    other, meets the bound to the guard's rounding, the GPU's where the
//!    CPU's is;
//! 3. a crossing at a leg's very start switches the region where the
//!    trajectory stands: no leg of no time (a sample in one read NaN), and
//!    runs count none;
//! 4. a NaN step is no crossing on either side (one rule);
//! 5. with the film's near zone taken in sub-legs, the period-1 orbit of
//!    MWF near its period doubling has the same |μ1| at 4, 8 and 32
//!    substeps, monotone in speed, with one doubling.

// `!(x <= 1)` is how these tests say "beyond the step, or NaN": no crossing.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

mod common;

use common::*;
use gearlube_gpu::config::{Simulation, Substeps, parse_str};
use gearlube_gpu::engine::execute;
use gearlube_gpu::gpu::layout::CrossingProbe;
use gearlube_gpu::gpu::{Gpu, Kernel, crossing_probe};
use gearlube_gpu::model::physics::{CONTACT_APART, CONTACT_DRIVE};
use gearlube_gpu::model::*;
use gearlube_gpu::orbit::{Newton, Seed, refine};
use gearlube_gpu::schedule::{Lane, grid_lanes};
use gearlube_gpu::stepping::events::{Frame, REGION_SAT_DRIVE, Traj, crossing, leg, leg_theta};
use std::sync::OnceLock;

fn gpu() -> &'static Gpu {
    static G: OnceLock<Gpu> = OnceLock::new();
    G.get_or_init(|| open_gpu(true))
}

fn params<R: Real>(model: Model) -> Params<R> {
    Params::new(&physical(0.25), &options(model, ContactProfile::Exact))
}

/// A small generator for the synthetic steps (no dependency).
struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// One step: the Hermite data and the region it starts in.
#[derive(Clone, Copy, Debug)]
struct Step {
    e0: f64,
    v0: f64,
    e1: f64,
    v1: f64,
    h: f64,
    region: u32,
}

const H: f64 = 1e-6;

/// Steps of DNF in drive-flank contact that leave it (the lower bound
/// e_b = −δ_s): the decelerating kind (the cubic's minimum a little past
/// the bound, by 1e-16 … 1e-8 m, so G' → 0 at the bracket's end) and any
/// kind (random ends and rates, the start inside by up to a step's travel
/// or on the bound: transversal crossings, grazes, re-exits); and steps of
/// MWF apart by the saturation band (its edge, and the flank beyond it).
fn steps(p: &Params<f64>, pw: &Params<f64>, n: usize) -> Vec<(usize, Step)> {
    let mut rng = Lcg(0x5eed_2026_1223);
    let eb = -p.delta_s;
    let mut out = vec![];
    while out.len() < n {
        let scale = 1e-7 * 10f64.powf(rng.next() - 0.5);
        let kind = out.len() % 3;
        let (e0, v0, e1, v1) = if kind == 0 {
            let tm = 0.05 + 1.25 * rng.next();
            let depth = 10f64.powf(-16.0 + 8.0 * rng.next());
            let k = scale * (0.3 + rng.next());
            let l = scale * (rng.next() - 0.5) * 0.6;
            let e = |t: f64| eb - depth + k * (t - tm).powi(2) + l * (t - tm).powi(3);
            let de = |t: f64| 2.0 * k * (t - tm) + 3.0 * l * (t - tm).powi(2);
            (e(0.0), de(0.0), e(1.0), de(1.0))
        } else {
            let on = rng.next() < 0.3;
            let e0 = if on {
                eb
            } else {
                eb + scale * rng.next().powi(3)
            };
            let r = |rng: &mut Lcg| scale * 4.0 * (rng.next() - 0.5);
            (e0, r(&mut rng), eb + r(&mut rng), r(&mut rng))
        };
        if e0 < eb {
            continue;
        }
        out.push((
            0,
            Step {
                e0,
                v0: v0 / H,
                e1,
                v1: v1 / H,
                h: H,
                region: CONTACT_DRIVE,
            },
        ));
        // the film's model, apart near the saturation band: below its edge
        // (saturated) or above
        let ebw = -pw.delta_s - pw.h_min;
        let sat = rng.next() < 0.5;
        let x0 = ebw + if sat { 0.5 } else { -3.0 } * pw.h_min * rng.next();
        let r = |rng: &mut Lcg| scale * 4.0 * (rng.next() - 0.5);
        let (v0, e1, v1) = (r(&mut rng), x0 + r(&mut rng), r(&mut rng));
        let region = CONTACT_APART | if sat { REGION_SAT_DRIVE } else { 0 };
        out.push((
            1,
            Step {
                e0: x0,
                v0: v0 / H,
                e1,
                v1: v1 / H,
                h: H,
                region,
            },
        ));
    }
    out
}

fn cpu_crossing<R: Real>(p: &Params<R>, s: &Step) -> (R, u32) {
    crossing(
        p,
        s.region,
        R::c(s.e0),
        R::c(s.v0),
        R::c(s.e1),
        R::c(s.v1),
        R::c(s.h),
    )
}

fn gpu_crossings<R: Real>(ps: &[Params<R>], steps: &[(usize, Step)]) -> Vec<[R; 2]> {
    let kernel = Kernel::<R>::new(gpu()).expect("kernel compiles");
    let probes: Vec<CrossingProbe<R>> = steps
        .iter()
        .map(|(i, s)| CrossingProbe {
            e0: R::c(s.e0),
            v0: R::c(s.v0),
            e1: R::c(s.e1),
            v1: R::c(s.v1),
            h: R::c(s.h),
            region: s.region,
            instance: *i as u32,
        })
        .collect();
    crossing_probe(gpu(), &kernel, ps, &probes).expect("crossing probe runs")
}

/// e on a step's Hermite at θ, in f64 from the step's data as the
/// precision rounds them.
fn hermite_at<R: Real>(s: &Step, th: f64) -> f64 {
    let (e0, v0, e1, v1, h) = (
        R::c(s.e0).f64(),
        R::c(s.v0).f64(),
        R::c(s.e1).f64(),
        R::c(s.v1).f64(),
        R::c(s.h).f64(),
    );
    let (c1, de) = (h * v0, e1 - e0);
    let c2 = 3.0 * de - h * (2.0 * v0 + v1);
    let c3 = h * (v0 + v1) - 2.0 * de;
    e0 + th * (c1 + th * (c2 + th * c3))
}

// ---------------------------------------------------------------------------
// 1. a re-exit through the bound just crossed
// ---------------------------------------------------------------------------

/// The unit case on the drive flank's bound e_b: e = e_b + S (θ −
/// 1.5 θ²), S = 1e-7 m (e'(0) = S, e(1) = e_b − S/2, e'(1) = −2S): entered
/// at θ = 0 (on the bound, or 1e-15 m beyond it), in until θ = 1/3, out by
/// the same bound at θ = 2/3. Before: both backends returned θ* = 0 (the
/// bound moved to the start, the regula-falsi point 0, Newton at G = 0
/// stays), and the step burned its four crossings on zero-time legs.
fn re_exit<R: Real>() {
    let p = params::<f64>(Model::DNF);
    let pr = params::<R>(Model::DNF);
    let eb = -p.delta_s;
    let s = 1e-7;
    let cases: Vec<(usize, Step)> = [0.0, -1e-15, -1e-13]
        .into_iter()
        .map(|off| {
            (
                0,
                Step {
                    e0: eb + off,
                    v0: s / H,
                    e1: eb - 0.5 * s,
                    v1: -2.0 * s / H,
                    h: H,
                    region: CONTACT_DRIVE,
                },
            )
        })
        .collect();
    let g = gpu_crossings(std::slice::from_ref(&pr), &cases);
    for ((_, st), gq) in cases.iter().zip(&g) {
        let (th, entered) = cpu_crossing(&pr, st);
        // f32: the cubic's coefficients are rounded to 1e-7 of S, the
        // root moves by that over e'(2/3) = −S; a start beyond the bound
        // is the bound moved there (the exit by off/S later)
        let tol = if R::WIDE {
            1e-9 + 2.0 * (st.e0 - eb).abs() / s
        } else {
            1e-5
        };
        for (side, t, r) in [
            ("CPU", th.f64(), entered),
            ("GPU", gq[0].f64(), gq[1].f64() as u32),
        ] {
            assert!(
                (t - 2.0 / 3.0).abs() < tol,
                "{side} {}: start {:e} m off the bound, exit at θ {t}, not 2/3",
                R::WGSL,
                st.e0 - eb
            );
            assert_eq!(r, CONTACT_APART, "{side}: the region entered");
        }
    }
}

#[test]
fn a_re_exit_through_the_bound_just_crossed_is_found_on_both_backends() {
    re_exit::<f32>();
    re_exit::<f64>();
}

// ---------------------------------------------------------------------------
// 2. every crossing meets its bound, the GPU's where the CPU's is
// ---------------------------------------------------------------------------

fn twins<R: Real>() {
    let p = params::<f64>(Model::DNF);
    let pw = params::<f64>(Model::MWF);
    let ps = [params::<R>(Model::DNF), params::<R>(Model::MWF)];
    let cases = steps(&p, &pw, 30_000);
    let g = gpu_crossings(&ps, &cases);
    let (mut found, mut worst, mut worst_twin) = (0, 0.0f64, 0.0f64);
    for ((i, st), gq) in cases.iter().zip(&g) {
        let (th, entered) = cpu_crossing(&ps[*i], st);
        let (tg, eg) = (gq[0], gq[1].f64() as u32);
        assert_eq!(
            th <= R::one(),
            tg <= R::one(),
            "{}: one side finds a crossing, the other not: {st:?} CPU {th:?} GPU {tg:?}",
            R::WGSL
        );
        if th > R::one() {
            continue;
        }
        found += 1;
        assert_eq!(entered, eg, "{}: the region entered at {st:?}", R::WGSL);
        // the twins' θ: the same iterations on the same numbers, but the
        // GPU's division and sqrt may round otherwise (WGSL allows 2.5 ulp
        // for f32 division): a few ulps of θ
        let d = (th.f64() - tg.f64()).abs();
        worst_twin = worst_twin.max(d);
        assert!(
            d <= 64.0 * R::epsilon().f64(),
            "{}: θ* CPU {th:?}, GPU {tg:?} at {st:?}",
            R::WGSL
        );
        // the crossing meets the bound it crosses (a bound moved to a start
        // beyond it by a rounding is met there: left out)
        let bound = if *i == 0 || entered == CONTACT_DRIVE {
            -p.delta_s
        } else {
            -pw.delta_s - pw.h_min
        };
        let bound = R::c(bound).f64();
        let miss = (hermite_at::<R>(st, th.f64()) - bound).abs();
        if th.f64() > 0.0 {
            worst = worst.max(miss);
        }
    }
    eprintln!(
        "{}: {found} crossings of {} steps, worst miss of the bound {worst:e} m, CPU/GPU θ at most {worst_twin:e} apart",
        R::WGSL,
        cases.len()
    );
    assert!(found > 5_000, "too few crossings: {found}");
    // the guard's rounding (its tolerance: ε times the sum of its
    // coefficients, ~3e-13 m in f32 for steps that travel 1 µm, ~6e-22 in
    // f64) and as much again for this f64 evaluation of the rounded cubic;
    // before, 3 (f32) and 4 (f64) fixed Newton iterations missed by up to
    // 1.8e-8 and 2.8e-9 m
    let limit = if R::WIDE { 1e-20 } else { 1e-12 };
    assert!(
        worst <= limit,
        "{}: a crossing misses its bound by {worst:e} m",
        R::WGSL
    );
}

#[test]
fn crossings_meet_their_bound_and_the_gpu_finds_the_cpus() {
    twins::<f32>();
    twins::<f64>();
}

// ---------------------------------------------------------------------------
// 3. a crossing at a leg's start: the region switches in place
// ---------------------------------------------------------------------------

/// A step of DNF in drive contact that starts a rounding (1e-15 m) beyond
/// the bound heading out at 1 m/s (as a redo can leave it): its trial leg
/// finds the crossing at θ* = 0. Before, the step took a redo leg of one
/// phase unit and no time, and a sample inside it (rel 0, a fraction of a
/// unit on) read its Hermite at (t − τ0)/0: NaN (the GPU marked the row
/// diverged). Now the region switches where the trajectory stands: every
/// accepted leg has time, and the sample is finite.
#[test]
fn a_crossing_at_a_legs_start_switches_the_region_in_place() {
    let p = params::<f64>(Model::DNF);
    let e = -p.delta_s - 1e-15;
    let v = -1.0;
    let a = gearlube_gpu::model::physics::forces(&p, 0, 100.0, e, v).accel;
    let fr = Frame {
        b: 1 << 30,
        adv: 1 << 20,
        h: 1e-6,
        omega: 100.0,
        mesh_locked: false,
        flags: 0,
        end_flags: 0,
        sub_min: 1 << 10,
    };
    let mut t = Traj {
        e,
        v,
        a,
        region: CONTACT_DRIVE,
        ..Traj::default()
    };
    t.begin_step();
    let mut legs = vec![];
    while !t.step_done(fr.adv) && legs.len() < 16 {
        legs.push(leg(&p, &fr, &mut t, true));
    }
    assert!(t.step_done(fr.adv), "the step ended: {legs:?}");
    assert_eq!(t.region & 3, CONTACT_APART, "it left the flank");
    for lo in legs.iter().filter(|l| l.accepted) {
        assert!(lo.h > 0.0, "an accepted leg of no time: {lo:?}");
        assert!(!lo.zero_time);
        // a sample half a phase unit after the step's start
        if lo.q0 == 0 {
            let th = leg_theta(&fr, lo, 0, 1 << 31);
            assert!(
                th.is_finite() && (0.0..=1.0).contains(&th),
                "the sample's θ: {th}"
            );
        }
    }
    assert!(
        legs.iter().any(|l| !l.accepted && l.h == 0.0),
        "the switch in place: {legs:?}"
    );
}

/// The run-level count: the bench's spread grid (MWF, 1000–6000 rpm ×
/// 0.02–5.2 Pa s, contact located, mesh-locked) on both backends writes
/// its legs of no time in the manifest's `zero_time_legs`: 0.
#[test]
fn runs_count_no_legs_of_no_time() {
    let cfg = parse_str(
        "model = \"MWF\"\n[simulation]\ndiscard = 2000\naverage = 2000\nsubsteps = 2\n\
         stepping = \"mesh-locked\"\ncontact_events = \"located\"\n\
         [grid]\nspeed_rpm = [1000.0, 1300.0, 1700.0, 2200.0, 2900.0, 3700.0, 4800.0, 6000.0]\n\
         viscosity = [0.02, 0.05, 0.12, 0.3, 0.8, 2.0, 5.2]\n",
        "spread.toml",
    )
    .expect("config");
    let lanes = grid_lanes(&cfg).expect("lanes");
    for on_gpu in [false, true] {
        let out = execute(&lanes, &cfg.sim, on_gpu.then(gpu), &|_, _| {}, &|| false).expect("run");
        assert_eq!(out.info.legs.zero_time_legs, 0, "GPU {on_gpu}");
    }
}

// ---------------------------------------------------------------------------
// 4. NaN: no crossing on either side
// ---------------------------------------------------------------------------

/// A step gone non-finite: the CPU took a NaN θ* for a crossing (`th > 1`
/// false) where the kernel took none (`θ ≤ 1` false); both now say none,
/// and stay in the region.
#[test]
fn a_nan_step_is_no_crossing_on_either_side() {
    let p = params::<f64>(Model::MWF);
    let eb = -p.delta_s;
    let nan = f64::NAN;
    let cases: Vec<(usize, Step)> = [
        (eb + 1e-8, 0.1, nan, 0.1),
        (eb + 1e-8, nan, eb - 1e-8, 0.1),
        (nan, 0.1, eb - 1e-8, 0.1),
    ]
    .into_iter()
    .map(|(e0, v0, e1, v1)| {
        (
            0,
            Step {
                e0,
                v0,
                e1,
                v1,
                h: H,
                region: CONTACT_DRIVE,
            },
        )
    })
    .collect();
    let g = gpu_crossings(&[params::<f64>(Model::MWF)], &cases);
    for ((_, st), gq) in cases.iter().zip(&g) {
        let (th, r) = cpu_crossing(&p, st);
        assert!(!(th <= 1.0), "CPU: a crossing at {th} of {st:?}");
        assert!(!(gq[0] <= 1.0), "GPU: a crossing at {} of {st:?}", gq[0]);
        assert_eq!((r, gq[1] as u32), (CONTACT_DRIVE, CONTACT_DRIVE));
    }
}

// ---------------------------------------------------------------------------
// 5. the film's near zone, resolved
// ---------------------------------------------------------------------------

/// The table: MWF, exact profile, 0.25 Pa s, the period-1 orbit of
/// the upper branch near its period doubling, each speed's orbit refined
/// (CPU f64) from the previous speed's fixed point. Before (no sub-legs in
/// the film's near zone) |μ1| at 8 substeps was 0.932, 1.016, 0.944,
/// 0.974, 1.071, 0.969, 1.112 (32 substeps: 0.867, 0.946, 0.978, 0.991,
/// 1.003, 1.020, 1.051; an independent shooting code 0.868, 0.945, 0.976,
/// 0.990, 1.006, 1.018, 1.049). Now 4 and 8 substeps are within 0.01 of 32
/// (measured: 1.3e-3), |μ1| grows as the speed falls, and crosses 1 once.
#[test]
fn the_upper_branch_doubles_once_at_every_substep_count() {
    let speeds = [1290.0, 1275.0, 1268.0, 1265.0, 1262.0, 1258.0, 1250.0];
    let mut table: Vec<Vec<f64>> = vec![];
    for n in [4, 8, 32] {
        let cfg = parse_str(
            &format!(
                "model = \"MWF\"\n[simulation]\nsubsteps = {n}\nstepping = \"mesh-locked\"\n\
                 contact_events = \"located\"\nprecision = \"f64\"\n"
            ),
            "upper.toml",
        )
        .expect("config");
        let sim = Simulation {
            substeps: Substeps::Fixed(n),
            ..cfg.sim.clone()
        };
        let dte_static = cfg.phys.derived().dte_static;
        let mut x = [2.4993594229546525e-4 - dte_static, 3.722590855205326e-1];
        let mut row = vec![];
        for &rpm in &speeds {
            let seed = Seed {
                lane: Lane {
                    phys: cfg.phys.clone(),
                    opt: cfg.opt,
                    speeds: vec![rpm],
                    ..Lane::default()
                },
                x,
                period: 1,
            };
            let o = refine(&[seed], &sim, None, &Newton::for_precision(false), &|| {
                false
            })
            .expect("refine")
            .remove(0);
            assert!(o.converged, "{n} substeps, {rpm} rpm: {o:?}");
            x = o.x;
            row.push(o.multipliers[0][0].hypot(o.multipliers[0][1]));
        }
        eprintln!("{n:2} substeps: |μ1| {row:.4?}");
        table.push(row);
    }
    for (k, &rpm) in speeds.iter().enumerate() {
        for i in 0..2 {
            assert!(
                (table[i][k] - table[2][k]).abs() <= 0.01,
                "{rpm} rpm: |μ1| {:.4} at {} substeps, {:.4} at 32",
                table[i][k],
                [4, 8][i],
                table[2][k]
            );
        }
    }
    for row in &table {
        assert!(
            row.windows(2).all(|w| w[1] > w[0]),
            "|μ1| not monotone in speed: {row:?}"
        );
        let crossings = row
            .windows(2)
            .filter(|w| (w[0] < 1.0) != (w[1] < 1.0))
            .count();
        assert_eq!(crossings, 1, "one period doubling: {row:?}");
    }
}
