//! The WGSL kernel against its CPU twin, on whatever adapter `Gpu::open`
//! picks (Mesa's lavapipe where the test command installs it). These tests
//! fail, saying why, when no adapter is there (never a silent pass).
//!
//! 1. `probe` (forces at given states) term by term against `physics::forces`;
//! 2. whole runs of the reference points, and of points that reach what
//!    they do not (a film that never lets the flanks touch, the back flank,
//!    films = "both", film_in_contact), f32 and f64, against CPU f64 RK4;
//! 3. chunking (samples per dispatch) changes nothing;
//! 4. runs far longer than lavapipe's 65,535-iteration loop cap, a dispatch
//!    2% over the cap is cut short (the runner's count is the driver's), and
//!    the largest chunk the runner allows completes;
//! 5. a diverging lane is reported and leaves the others untouched.

// `!(x <= tol)` is how these tests say "beyond the tolerance, or NaN": a
// NaN must fail, which `x > tol` would let through.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

mod common;

use common::*;
use gearlube_gpu::gpu::layout::Probe;
use gearlube_gpu::gpu::{Batch, Gpu, Kernel, probe, run_batch, shader};
use gearlube_gpu::model::physics::{self, CONTACT_APART, CONTACT_BACK, CONTACT_DRIVE, Forces};
use gearlube_gpu::model::*;
use gearlube_gpu::observe::moments::{METRIC_NAMES, STATUS_DIVERGED, STATUS_NOT_RUN, STATUS_OK};
use gearlube_gpu::solver::{Metrics, Start, Window, run_lane};
use gearlube_gpu::stepping::ContactEvents;
use gearlube_gpu::stepping::Stepping;
use gearlube_gpu::stepping::sample_locked::Rk4;
use rayon::prelude::*;
use std::fmt::Write as _;
use std::sync::OnceLock;
use std::time::Instant;

const DT: f64 = 1e-5;

/// Runs lanes built by `common::lanes` on the GPU from static equilibrium.
fn gpu_run<R: Real>(
    gpu: &Gpu,
    kernel: &Kernel<R>,
    params: &[Params<R>],
    speeds: &[Speed<R>],
    win: Window,
    substeps: u32,
    chunk: u32,
) -> Vec<Metrics<R>> {
    let start = vec![(R::zero(), R::zero(), 0u32); params.len()];
    gpu_run_from(gpu, kernel, params, speeds, win, substeps, chunk, &start)
}

/// The same from given (e, v, psi) starts.
#[allow(clippy::too_many_arguments)]
fn gpu_run_from<R: Real>(
    gpu: &Gpu,
    kernel: &Kernel<R>,
    params: &[Params<R>],
    speeds: &[Speed<R>],
    win: Window,
    substeps: u32,
    chunk: u32,
    start: &[(R, R, u32)],
) -> Vec<Metrics<R>> {
    let start: Vec<Start<R>> = start
        .iter()
        .map(|&(e, v, psi)| Start {
            e,
            v,
            psi,
            ..Start::default()
        })
        .collect();
    let lanes = (params, speeds, start.as_slice());
    sample_locked_batch(
        gpu,
        kernel,
        lanes,
        win,
        substeps,
        chunk,
        ContactEvents::Stepped,
    )
    .metrics
}

/// A batch's lanes: their parameters, speeds and starts.
type Lanes<'a, R> = (&'a [Params<R>], &'a [Speed<R>], &'a [Start<R>]);

/// Sample-locked lanes through the kernel directly, `chunk` samples a
/// dispatch at most.
fn sample_locked_batch<R: Real>(
    gpu: &Gpu,
    kernel: &Kernel<R>,
    (params, speeds, start): Lanes<'_, R>,
    win: Window,
    substeps: u32,
    chunk: u32,
    events: ContactEvents,
) -> gearlube_gpu::gpu::BatchOut<R> {
    run_batch(
        gpu,
        kernel,
        &Batch {
            params,
            speeds,
            rows: speeds.len(),
            discard: win.discard,
            average: win.average,
            substeps,
            chunk,
            shape: shader::LoopShape {
                substeps,
                mesh_cuts: None,
                located: events == ContactEvents::Located,
            },
            start,
            ends: false,
            stepping: Stepping::SampleLocked,
            events,
            points: 0,
            orders: &[],
            lyapunov: None,
            plugins: 0,
        },
        &mut |_| {},
        &|| false,
    )
    .unwrap_or_else(|e| panic!("GPU run failed: {e:#}"))
}

/// The same lanes through the CPU twin (`run_lane` with RK4), rows in the
/// same order as the GPU's.
fn cpu_run<R: Real>(
    params: &[Params<R>],
    speeds: &[Speed<R>],
    win: Window,
    substeps: u32,
) -> Vec<Metrics<R>> {
    let mut out = vec![Metrics::<R>::default(); speeds.len()];
    for p in params {
        let first = p.speed_first as usize;
        let sp = &speeds[first..first + p.speed_count as usize];
        let mut rk4 = Rk4::new(DT, substeps, ContactEvents::Stepped);
        let (m, _) = run_lane(p, sp, win, &mut rk4, Start::default(), |_| {});
        out[p.out_first as usize..p.out_first as usize + m.len()].copy_from_slice(&m);
    }
    out
}

/// Mesa's llvmpipe (lavapipe on Vulkan, or GL): the adapter these tests are
/// written for. Under CI=true it must be the one in use: on a real GPU the
/// loop-cap tests pass without testing anything.
fn software(gpu: &Gpu) -> bool {
    let sw = gpu.desc.name.contains("llvmpipe");
    if std::env::var("CI").is_ok_and(|v| v == "true") {
        assert!(
            sw,
            "CI runs the GPU tests on Mesa's software adapter (llvmpipe); this is {}",
            gpu.desc.name
        );
    }
    sw
}

/// Where the GPU f32 run differs from its CPU f32 twin, or None. The kernel
/// does the twin's operations in the twin's order: on llvmpipe every row of
/// these tests is bit-identical (measured: all of them), so any difference
/// is a bug. Another driver may contract a*b + c into an FMA (one f32
/// rounding, ~1e-7 in the probe test), which an attracting orbit does not
/// grow: there RDTE within 1e-6 and ODTE within 1e-5 (f32 against f64
/// differs by 8e-8 and 7e-6 on the reference points).
fn twin_difference(gpu: &Gpu, g: &Metrics<f32>, c: &Metrics<f32>) -> Option<String> {
    if g.status != c.status {
        return Some(format!("status GPU {} CPU {}", g.status, c.status));
    }
    if software(gpu) {
        return (g != c).then(|| format!("not bit-identical: GPU {g:?}\n  CPU {c:?}"));
    }
    let (r, o) = (
        rel(g.rdte as f64, c.rdte as f64, 0.0),
        rel(g.odte as f64, c.odte as f64, 0.0),
    );
    (!(r <= 1e-6 && o <= 1e-5)).then(|| format!("RDTE {r:.1e}, ODTE {o:.1e}: GPU {g:?} CPU {c:?}"))
}

// ---------------------------------------------------------------------------
// 1. term by term
// ---------------------------------------------------------------------------

const FORCE_NAMES: [&str; 10] = [
    "f_en",
    "f_hn_squeeze",
    "f_hn_entrain",
    "f_hn",
    "f_friction",
    "t_fp",
    "t_fg",
    "f_n",
    "t_mp",
    "accel",
];

fn force_reals<R: Real>(f: &Forces<R>) -> [f64; 10] {
    [
        f.f_en,
        f.f_hn_squeeze,
        f.f_hn_entrain,
        f.f_hn,
        f.f_friction,
        f.t_fp,
        f.t_fg,
        f.f_n,
        f.t_mp,
        f.accel,
    ]
    .map(|x| x.f64())
}

/// Natural scale of each quantity of `Forces`. A pure relative error means
/// nothing where a quantity passes through zero by cancellation: F_en = kδ +
/// c·v changes sign just before separation, F_hn is the drive film minus the
/// back film, the pair friction forces have opposite signs on the two sides
/// of the pitch point, and DTE'' = (F_static - F_n)/m_e + ... vanishes at
/// equilibrium. There a rounding of the *terms* shows up as an arbitrarily
/// large relative error of the *result*. So the error is taken relative to
/// max(|cpu|, scale), with scale the size the terms have in a loaded mesh:
/// - normal forces: the static tooth load F_static = T_d / r_p (~2129 N);
/// - friction forces: μ F_static, the Coulomb friction of the static load
///   (~106 N; hydrodynamic friction at η = 5.2 Pa s and h_min is of the same
///   order);
/// - friction torques: μ F_static r_p; the pinion mesh torque: T_d =
///   F_static r_p (150 N m);
/// - acceleration: F_static / m_e, what the static load alone would give.
fn force_scales(p: &Params<f64>) -> [f64; 10] {
    let fs = p.f_static;
    let ff = p.mu * fs;
    [
        fs,
        fs,
        fs,
        fs,
        ff,
        ff * p.r_p,
        ff * p.r_p,
        fs,
        fs * p.r_p,
        fs * p.inv_me,
    ]
}

const REGIONS: [&str; 6] = [
    "drive contact",
    "apart, saturated film (x < h_min)",
    "apart, thin film (h_min..20 h_min)",
    "apart, thick film",
    "apart, near the back flank",
    "back contact",
];

/// Where the pairs sit relative to the pitch point: in the double zone the
/// new pair is before it and the old one after it (both sides at once); in
/// the single zone the one pair is on either side.
const ZONES: [&str; 3] = [
    "double zone",
    "single zone, before pitch",
    "single zone, after pitch",
];

/// Every model x contact profile x film option x a low, the reference and
/// the paper's highest viscosity: 96 instances.
fn probe_instances<R: Real>() -> Vec<Params<R>> {
    let mut out = Vec::new();
    for model in Model::ALL {
        for profile in [ContactProfile::Exact, ContactProfile::Fourier30] {
            for films in [Films::Drive, Films::Both] {
                for film_in_contact in [false, true] {
                    for eta in [0.052, 0.25, 5.2] {
                        let opt = Options {
                            model,
                            profile,
                            films,
                            film_in_contact,
                        };
                        out.push(Params::new(&physical(eta), &opt));
                    }
                }
            }
        }
    }
    out
}

/// Random states per (instance, region): 96 x 6 x 32 = 18,432.
const PER_CELL: usize = 32;

/// The probe states (in f64) and the region each was drawn in.
fn probe_states(instances: &[Params<f64>]) -> (Vec<Probe<f64>>, Vec<usize>) {
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    let mut probes = Vec::new();
    let mut region_of = Vec::new();
    for (inst, p) in instances.iter().enumerate() {
        let (ds, b, hmin) = (p.delta_s, p.b, p.h_min);
        for region in 0..REGIONS.len() {
            for k in 0..PER_CELL {
                // e = DTE - DTE_static; the drive-flank gap is x = -(e + δ_s),
                // the back-flank gap 2b - x. k = 0 sits on the flank itself.
                let e = match region {
                    0 if k == 0 => -ds,
                    0 => -ds + rng.uniform(0.0, 3.0) * ds,
                    1 => -ds - hmin * rng.log_uniform(1e-3, 1.0),
                    2 => -ds - hmin * rng.log_uniform(1.0, 20.0),
                    3 => -ds - rng.uniform(20.0 * hmin, 2.0 * b - 20.0 * hmin),
                    4 => -ds - 2.0 * b + hmin * rng.log_uniform(1e-3, 20.0),
                    _ if k == 0 => -ds - 2.0 * b,
                    _ => -ds - 2.0 * b - rng.uniform(0.0, 3.0) * ds,
                };
                // DTE rates up to 2 m/s either way (a run reaches ~0.1), some
                // exactly zero (squeeze switched off)
                let v = if k % 10 == 1 {
                    0.0
                } else {
                    rng.log_uniform(1e-5, 2.0) * if rng.unit() < 0.5 { -1.0 } else { 1.0 }
                };
                // phases at the zone switch and the wrap, else uniform
                let psi = match k % 16 {
                    3 => p.zone_u - 1,
                    4 => p.zone_u,
                    5 => 0,
                    6 => u32::MAX,
                    _ => rng.next_u32(),
                };
                let rpm = rng.uniform(300.0, 6000.0);
                probes.push(Probe {
                    e,
                    v,
                    omega_p: std::f64::consts::PI * rpm / 30.0,
                    psi,
                    instance: inst as u32,
                });
                region_of.push(region);
            }
        }
    }
    (probes, region_of)
}

#[test]
fn probe_matches_cpu_forces_term_by_term() {
    let gpu = open_gpu(false);
    let kernel = Kernel::<f32>::new(&gpu).expect("f32 kernel compiles");
    let p32 = probe_instances::<f32>();
    let p64 = probe_instances::<f64>();
    let (probes64, region_of) = probe_states(&p64);
    let probes: Vec<Probe<f32>> = probes64
        .iter()
        .map(|q| Probe {
            e: q.e as f32,
            v: q.v as f32,
            omega_p: q.omega_p as f32,
            psi: q.psi,
            instance: q.instance,
        })
        .collect();

    let t = Instant::now();
    let out = probe(&gpu, &kernel, &p32, &probes).expect("probe runs");
    eprintln!(
        "{} probes on the GPU in {:.2} s",
        probes.len(),
        t.elapsed().as_secs_f64()
    );
    assert_eq!(out.len(), probes.len());

    let mut worst32 = [(0.0f64, 0usize); 10];
    let mut worst64 = [(0.0f64, 0usize); 10];
    let mut bit_identical = 0usize;
    let mut f64_other_contact = 0usize;
    let mut cover = [[0usize; 3]; 6];
    // (film force in drive contact, in back contact, back film apart,
    //  Coulomb friction, hydrodynamic friction)
    let mut exercised = [0usize; 5];
    for (i, (q, g)) in probes.iter().zip(&out).enumerate() {
        let p = &p32[q.instance as usize];
        let pd = &p64[q.instance as usize];
        let c32 = physics::forces(p, q.psi, q.omega_p, q.e, q.v);
        // the f64 twin at the very same (f32-rounded) inputs
        let c64 = physics::forces(pd, q.psi, q.omega_p as f64, q.e as f64, q.v as f64);
        assert_eq!(
            (g.contact, g.pairs),
            (c32.contact, c32.pairs),
            "probe {i} ({}, instance {}): contact/pairs differ from the CPU",
            REGIONS[region_of[i]],
            q.instance
        );

        // the generator hits what it aims at (the flank itself, k = 0, may
        // round to either side)
        let k = i % PER_CELL;
        let want = match region_of[i] {
            0 => CONTACT_DRIVE,
            5 => CONTACT_BACK,
            _ => CONTACT_APART,
        };
        assert!(
            k == 0 || c32.contact == want,
            "probe {i} not in {}",
            REGIONS[region_of[i]]
        );
        if region_of[i] == 1 {
            assert!(-(q.e as f64 + pd.delta_s) < pd.h_min);
        }
        let s_new = physics::contact_point(pd, physics::phase_real::<f64>(q.psi));
        let zone = if q.psi < p.zone_u {
            assert!(s_new < pd.s_p && s_new + pd.p_b > pd.s_p);
            0
        } else if s_new < pd.s_p {
            1
        } else {
            2
        };
        cover[region_of[i]][zone] += 1;
        let has_film = p.flags & physics::FLAG_FILM != 0;
        let film_nonzero = c32.f_hn_squeeze != 0.0 || c32.f_hn_entrain != 0.0;
        exercised[0] += (c32.contact == CONTACT_DRIVE && film_nonzero) as usize;
        exercised[1] += (c32.contact == CONTACT_BACK && film_nonzero) as usize;
        exercised[2] +=
            (region_of[i] == 4 && p.flags & physics::FLAG_FILMS_BOTH != 0 && has_film) as usize;
        let friction = p.flags & physics::FLAG_FRICTION != 0 && c32.f_friction != 0.0;
        exercised[3] += (friction && c32.contact != CONTACT_APART) as usize;
        exercised[4] += (friction && c32.contact == CONTACT_APART) as usize;

        let scales = force_scales(pd);
        let (gr, cr, cd) = (force_reals(g), force_reals(&c32), force_reals(&c64));
        assert!(
            gr.iter().all(|x| x.is_finite()),
            "probe {i}: non-finite GPU forces {g:?}"
        );
        bit_identical += (gr == cr) as usize;
        for k in 0..10 {
            let r = rel(gr[k], cr[k], scales[k]);
            if r.is_nan() || r > worst32[k].0 {
                worst32[k] = (r, i);
            }
            // f32 and f64 may disagree about contact right on a flank
            if c64.contact == g.contact {
                let r = rel(gr[k], cd[k], scales[k]);
                if r.is_nan() || r > worst64[k].0 {
                    worst64[k] = (r, i);
                }
            }
        }
        f64_other_contact += (c64.contact != g.contact) as usize;
    }

    // one report, printed at once (the tests run in parallel)
    let mut rep = format!("coverage (rows: region, columns: {ZONES:?}):\n");
    for (r, row) in cover.iter().enumerate() {
        writeln!(rep, "  {:<36} {:?}", REGIONS[r], row).unwrap();
    }
    writeln!(
        rep,
        "exercised: film in drive contact {}, in back contact {}, probes near the back flank with \
         films = both {}, Coulomb friction {}, hydrodynamic friction {}",
        exercised[0], exercised[1], exercised[2], exercised[3], exercised[4]
    )
    .unwrap();
    writeln!(
        rep,
        "{bit_identical} of {} probes bit-identical to CPU f32 in all ten reals; the f64 twin \
         sees another contact at {f64_other_contact} probes on a flank",
        probes.len()
    )
    .unwrap();
    writeln!(
        rep,
        "worst |gpu - cpu| / max(|cpu|, scale): GPU f32 vs CPU f32 (GPU f32 vs CPU f64, information)"
    )
    .unwrap();
    for k in 0..10 {
        let (r, i) = worst32[k];
        let (r64, i64) = worst64[k];
        writeln!(
            rep,
            "  {:>13}: {:.2e} ({})   ({:.2e}, {})",
            FORCE_NAMES[k], r, REGIONS[region_of[i]], r64, REGIONS[region_of[i64]]
        )
        .unwrap();
    }
    eprint!("{rep}");
    for (r, row) in cover.iter().enumerate() {
        for (z, &n) in row.iter().enumerate() {
            assert!(n >= 100, "only {n} probes in {} / {}", REGIONS[r], ZONES[z]);
        }
    }
    assert!(
        exercised.iter().all(|&n| n >= 100),
        "a model option was hardly exercised: {exercised:?}"
    );
    // The kernel runs the twin's operations in the twin's order, so only
    // the driver's freedom to contract a*b + c into an FMA (Vulkan allows
    // it) separates them: one or two f32 roundings (6e-8 each) per term,
    // amplified at most by the cancellation that the scales absorb
    // [1.4e-7 at worst, hydrodynamic friction in a thin film; printed
    // above]: 1.5e-6. A wrong term or operand is >= 1e-3.
    for k in 0..10 {
        let (r, i) = worst32[k];
        assert!(
            r <= 1.5e-6,
            "{}: GPU {:e} vs CPU {:e} (relative {r:.2e}) at probe {i} {:?}, instance {} ({})",
            FORCE_NAMES[k],
            force_reals(&out[i])[k],
            force_reals(&physics::forces(
                &p32[probes[i].instance as usize],
                probes[i].psi,
                probes[i].omega_p,
                probes[i].e,
                probes[i].v
            ))[k],
            probes[i],
            probes[i].instance,
            REGIONS[region_of[i]]
        );
    }
}

/// The f64 kernel at the same states: its forces are the twin's to rounding.
#[test]
fn probe_f64_matches_cpu_f64() {
    let gpu = open_gpu(true);
    let kernel = Kernel::<f64>::new(&gpu).expect("f64 kernel compiles");
    let p64 = probe_instances::<f64>();
    let (probes, region_of) = probe_states(&p64);
    let out = probe(&gpu, &kernel, &p64, &probes).expect("probe runs");
    assert_eq!(out.len(), probes.len());
    let mut worst = [(0.0f64, 0usize); 10];
    let mut bit_identical = 0;
    for (i, (q, g)) in probes.iter().zip(&out).enumerate() {
        let p = &p64[q.instance as usize];
        let c = physics::forces(p, q.psi, q.omega_p, q.e, q.v);
        assert_eq!((g.contact, g.pairs), (c.contact, c.pairs), "probe {i}");
        let (gr, cr) = (force_reals(g), force_reals(&c));
        bit_identical += (gr == cr) as usize;
        let scales = force_scales(p);
        for k in 0..10 {
            let r = rel(gr[k], cr[k], scales[k]);
            if r.is_nan() || r > worst[k].0 {
                worst[k] = (r, i);
            }
        }
    }
    let mut rep = format!(
        "GPU f64 probe: {bit_identical} of {} bit-identical to CPU f64; worst:",
        probes.len()
    );
    for k in 0..10 {
        write!(rep, " {} {:.1e}", FORCE_NAMES[k], worst[k].0).unwrap();
    }
    eprintln!("{rep}");
    // The same f64 operations in the same order with the same polynomials;
    // an FMA contraction is one f64 rounding (1.1e-16) per term, amplified
    // by the cancellation the scales absorb [2.7e-16, friction; printed
    // above]: 3e-15, and an f32 constant or operation slipping into the
    // f64 kernel is ~1e-7.
    for k in 0..10 {
        let (r, i) = worst[k];
        assert!(
            r <= 3e-15,
            "{}: {r:.2e} at probe {i} {:?} ({})",
            FORCE_NAMES[k],
            probes[i],
            REGIONS[region_of[i]]
        );
    }
}

// ---------------------------------------------------------------------------
// 2. the reference points, and points that exercise what they do not,
//    end to end
// ---------------------------------------------------------------------------

/// The window of tests/data/reference_points.json.
const REF_WIN: Window = Window {
    discard: 100_000,
    average: 20_000,
};

/// One operating point run on both sides from a given start.
#[derive(Clone, Debug)]
struct Case {
    label: String,
    phys: Physical,
    opt: Options,
    rpm: f64,
    substeps: u32,
    /// (e, v, psi) at the start
    start: (f64, f64, u32),
    /// an attracting periodic orbit: rounding is forgotten within a few
    /// damping times, f32 and f64 trajectories stay together and the f32
    /// comparison is pointwise; otherwise only f64 vs f64 is
    attracting: bool,
}

fn ref_cases() -> Vec<Case> {
    reference_points()
        .into_iter()
        .map(|pt| Case {
            label: pt.label(),
            phys: physical(pt.viscosity),
            opt: options(pt.model, pt.profile),
            rpm: pt.rpm,
            substeps: pt.substeps,
            start: (0.0, 0.0, 0),
            attracting: true,
        })
        .collect()
}

/// What the reference points never reach: the film that never lets the
/// flanks touch (min_film > 0), the back flank, films = "both",
/// film_in_contact, friction under the film. Substeps as `auto` picks them.
fn extra_cases() -> Vec<Case> {
    let auto = |phys: &Physical, opt: &Options| {
        gearlube_gpu::schedule::substeps::choose(
            &gearlube_gpu::schedule::substeps::bound(phys, opt, DT),
            gearlube_gpu::config::Substeps::Auto,
        )
        .0
    };
    let mut out = vec![];
    let mut add = |label: &str, phys: Physical, opt: Options, rpm: f64, start, attracting| {
        out.push(Case {
            label: label.into(),
            substeps: auto(&phys, &opt),
            phys,
            opt,
            rpm,
            start,
            attracting,
        })
    };
    let base = options(Model::MWF, ContactProfile::Exact);
    let both = Options {
        films: Films::Both,
        ..base
    };
    let fic = Options {
        film_in_contact: true,
        ..base
    };
    let mnf = options(Model::MNF, ContactProfile::Exact);
    // the film carries the load, min_film ~2.2 um
    add(
        "MNF eta=5.2 4217 rpm, floating",
        physical(5.2),
        mnf,
        4217.0,
        (0.0, 0.0, 0),
        true,
    );
    add(
        "MWF eta=5.2 2011 rpm, floating",
        physical(5.2),
        base,
        2011.0,
        (0.0, 0.0, 0),
        true,
    );
    // between two films, never touching either flank
    let light = Physical {
        torque: 10.0,
        ..physical(0.25)
    };
    add(
        "MWF films=both T=10 4217 rpm",
        light.clone(),
        both,
        4217.0,
        (0.0, 0.0, 0),
        true,
    );
    add(
        "MWF films=both 4217 rpm",
        physical(0.25),
        both,
        4217.0,
        (0.0, 0.0, 0),
        true,
    );
    add(
        "MWF film_in_contact 3011 rpm",
        physical(0.25),
        fic,
        3011.0,
        (0.0, 0.0, 0),
        true,
    );
    add(
        "MWF film_in_contact 4217 rpm",
        physical(0.25),
        fic,
        4217.0,
        (0.0, 0.0, 0),
        true,
    );
    // a light load the film throws against the back flank: no periodic
    // orbit (f32 and f64 part), so only GPU f64 vs CPU f64 is pointwise
    let feather = Physical {
        torque: 0.001,
        ..physical(5.2)
    };
    add(
        "MWF eta=5.2 T=0.001 4217 rpm, back flank",
        feather,
        base,
        4217.0,
        (0.0, 0.0, 0),
        false,
    );
    // the impact oscillator of tests/steppers.rs (closed form there): both
    // flanks hit every cycle
    // (undamped, so rounding is never forgotten: not attracting)
    let (phys, e0) = impact_oscillator();
    add(
        "DNF impact oscillator",
        phys,
        options(Model::DNF, ContactProfile::Exact),
        3011.0,
        (e0, 0.0, 0),
        false,
    );
    out
}

/// No load, no damping, constant stiffness (contact ratio 1), started in
/// back contact 50 um deep: a rattle between the flanks whose contact
/// fractions and peak force have a closed form (tests/steppers.rs).
fn impact_oscillator() -> (Physical, f64) {
    let phys = Physical {
        torque: 0.0,
        damping_ratio: 0.0,
        contact_ratio: 1.0,
        ..Physical::default()
    };
    let b = 0.5 * phys.backlash;
    (phys, -2.0 * b - 50e-6)
}

/// CPU f64 RK4 of the cases, in order, both CPU cores.
fn cpu_cases(cases: &[Case]) -> Vec<Metrics<f64>> {
    cases
        .par_iter()
        .map(|c| {
            let (p, s) = lanes::<f64>(&[(c.phys.clone(), c.opt, vec![c.rpm])], c.substeps);
            let mut rk4 = Rk4::new(DT, c.substeps, ContactEvents::Stepped);
            let start = Start {
                e: c.start.0,
                v: c.start.1,
                psi: c.start.2,
                ..Start::default()
            };
            run_lane(&p[0], &s, REF_WIN, &mut rk4, start, |_| {}).0[0]
        })
        .collect()
}

/// CPU f64 RK4 of the reference points and the extra cases, computed once
/// and shared by the f32 and f64 GPU tests.
fn cpu_reference() -> &'static [Metrics<f64>] {
    static CELL: OnceLock<Vec<Metrics<f64>>> = OnceLock::new();
    CELL.get_or_init(|| {
        let t = Instant::now();
        let mut cases = ref_cases();
        cases.extend(extra_cases());
        let out = cpu_cases(&cases);
        eprintln!(
            "CPU f64 RK4 of {} points: {:.1} s",
            cases.len(),
            t.elapsed().as_secs_f64()
        );
        out
    })
}

/// The cases on the GPU, one batch per substeps value, in order.
fn gpu_cases<R: Real>(gpu: &Gpu, cases: &[Case]) -> Vec<Metrics<R>> {
    let kernel = Kernel::<R>::new(gpu).expect("kernel compiles");
    let mut out = vec![Metrics::<R>::default(); cases.len()];
    let mut substeps: Vec<u32> = cases.iter().map(|p| p.substeps).collect();
    substeps.sort();
    substeps.dedup();
    for ns in substeps {
        let idx: Vec<usize> = (0..cases.len())
            .filter(|&i| cases[i].substeps == ns)
            .collect();
        let specs: Vec<_> = idx
            .iter()
            .map(|&i| (cases[i].phys.clone(), cases[i].opt, vec![cases[i].rpm]))
            .collect();
        let (params, speeds) = lanes::<R>(&specs, ns);
        let start: Vec<(R, R, u32)> = idx
            .iter()
            .map(|&i| {
                let (e, v, psi) = cases[i].start;
                (R::c(e), R::c(v), psi)
            })
            .collect();
        let chunk = shader::max_chunk(shader::sample_locked(ns), REF_WIN.discard + REF_WIN.average);
        let t = Instant::now();
        let m = gpu_run_from(gpu, &kernel, &params, &speeds, REF_WIN, ns, chunk, &start);
        eprintln!(
            "GPU {} substeps {ns}: {} points in {:.1} s",
            R::WGSL,
            idx.len(),
            t.elapsed().as_secs_f64()
        );
        for (k, &i) in idx.iter().enumerate() {
            out[i] = m[k];
        }
    }
    out
}

/// How the difference of one metric is measured.
#[derive(Clone, Copy, Debug)]
enum Cmp {
    /// |gpu - cpu| / max(|cpu|, floor)
    Rel(f64),
    /// A DTE-valued metric (RDTE, mean, min, max): ~205 um of its value
    /// are backlash and static deflection, which both sides hold exactly,
    /// so the difference is taken relative to the dynamic part, the peak to
    /// peak of the motion (CPU dte_max - dte_min)
    Dev,
}

/// Tolerance of one metric.
struct Tol {
    tol: f64,
    cmp: Cmp,
}

fn diff(g: f64, c: f64, cmp: Cmp, cpu: &Metrics<f64>) -> f64 {
    match cmp {
        Cmp::Rel(floor) => rel(g, c, floor),
        Cmp::Dev => rel(g, c, 0.0) * c.abs() / (cpu.dte_max - cpu.dte_min).max(1e-12),
    }
}

/// Compares every metric of every case, prints the worst of each, and
/// returns the failures.
fn compare_metrics<R: Real>(
    what: &str,
    cases: &[Case],
    gpu: &[Metrics<R>],
    cpu: &[Metrics<f64>],
    tols: &[Tol; 12],
) -> Vec<String> {
    let mut failures = Vec::new();
    let mut worst = [(0.0f64, 0usize); 12];
    for i in 0..cases.len() {
        if gpu[i].status != STATUS_OK || cpu[i].status != STATUS_OK {
            failures.push(format!(
                "{}: status GPU {} CPU {}",
                cases[i].label, gpu[i].status, cpu[i].status
            ));
            continue;
        }
        let (g, c) = (
            gpu[i].reals().map(|x| x.f64()),
            cpu[i].reals().map(|x| x.f64()),
        );
        for k in 0..12 {
            let r = diff(g[k], c[k], tols[k].cmp, &cpu[i]);
            if r > worst[k].0 || r.is_nan() {
                worst[k] = (r, i);
            }
            if !(r <= tols[k].tol) {
                failures.push(format!(
                    "{}: {} GPU {:e} CPU {:e}: {r:.2e} > {:.1e}",
                    cases[i].label, METRIC_NAMES[k], g[k], c[k], tols[k].tol
                ));
            }
        }
    }
    let mut rep = format!("{what}: worst difference over {} points\n", cases.len());
    for k in 0..12 {
        let (r, i) = worst[k];
        writeln!(
            rep,
            "  {:>22}: {:.2e} (tolerance {:.1e}, {:?}) at {}",
            METRIC_NAMES[k], r, tols[k].tol, tols[k].cmp, cases[i].label
        )
        .unwrap();
    }
    eprint!("{rep}");
    failures
}

#[test]
fn reference_points_gpu_f32_vs_cpu_f64() {
    let gpu = open_gpu(false);
    let mut cases = ref_cases();
    assert_eq!(cases.len(), 72, "tests/data/reference_points.json changed");
    cases.extend(extra_cases());
    let all_cpu = cpu_reference();
    // f32 and f64 trajectories part where the orbit does not attract
    let keep: Vec<usize> = (0..cases.len()).filter(|&i| cases[i].attracting).collect();
    let cases: Vec<Case> = keep.iter().map(|&i| cases[i].clone()).collect();
    let c: Vec<Metrics<f64>> = keep.iter().map(|&i| all_cpu[i]).collect();
    let g = gpu_cases::<f32>(&gpu, &cases);
    let n = REF_WIN.average as f64;
    let h_min = Physical::default().roughness;
    // Both sides integrate the same RK4 with the same substeps from the same
    // start, so what separates them is f32 rounding alone: in the state
    // (the deviation e from static equilibrium, rounded to ~6e-8 of itself),
    // the forces and the streamed sums. Each tolerance is ~10x the worst
    // measured over the 72 reference points and the extra cases [in
    // brackets, with where; lavapipe, Mesa 22.3.6]. A wrong term, a wrong
    // operand or a missing first difference moves these by >= 1e-3.
    let t = |tol, cmp| Tol { tol, cmp };
    let tols = [
        // RDTE, mean, min, max: relative to the peak to peak of the motion
        // (Cmp::Dev). Worst where that motion is smallest, the flanks held
        // apart between two films (films=both, T = 10 N m: peak to peak
        // ~0.1 um) [3.2e-6, 9.0e-6, 2.6e-5, 8.8e-6 there; on the reference
        // points 4e-7 .. 2e-6]
        t(3e-5, Cmp::Dev),
        // ODTE: one-stage Coulomb sign flips at a pitch-point crossing that
        // f32 resolves differently (tests/steppers.rs) [7.1e-6, DWF 1217 rpm]
        t(7e-5, Cmp::Rel(0.0)),
        t(1e-4, Cmp::Dev),
        // std of DTE, summed about the state at the end of the discard in
        // blocks of 256 [5.4e-6, DWF 1217 rpm]
        t(5e-5, Cmp::Rel(0.0)),
        t(3e-4, Cmp::Dev),
        t(1e-4, Cmp::Dev),
        // separated / back-contact fraction: counts, so a difference is a
        // whole sample (1/n = 5e-5) or nothing; a sample within the f32-f64
        // difference of a flank may land on the other side. One sample is
        // the smallest bound there is [identical counts everywhere; 2.4e-8
        // is count/n rounded to f32]
        t(1.5 / n, Cmp::Rel(1.0)),
        t(1.5 / n, Cmp::Rel(1.0)),
        // minimum film, relative, zeros compared against h_min [5.7e-7, MWF
        // eta=5.2 2011 rpm, where the film never lets the flanks touch]
        t(6e-6, Cmp::Rel(h_min)),
        // peak F_en, F_hn, pinion torque: one sample each; 1 N floor only
        // against 0/0 for models without film [4.9e-7, 1.3e-6, 4.9e-7]
        t(5e-6, Cmp::Rel(1.0)),
        t(1.5e-5, Cmp::Rel(1.0)),
        t(5e-6, Cmp::Rel(1.0)),
    ];
    let failures = compare_metrics("GPU f32 vs CPU f64 RK4", &cases, &g, &c, &tols);
    assert!(
        failures.is_empty(),
        "{} failures:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

#[test]
fn reference_points_gpu_f64_vs_cpu_f64() {
    let gpu = open_gpu(true);
    assert!(
        gpu.desc.shader_f64,
        "the adapter ({}) must offer SHADER_F64 (lavapipe does)",
        gpu.desc.name
    );
    let mut cases = ref_cases();
    cases.extend(extra_cases());
    let g = gpu_cases::<f64>(&gpu, &cases);
    let c = cpu_reference();
    let identical = (0..cases.len()).filter(|&i| g[i] == c[i]).count();
    eprintln!(
        "GPU f64 Metrics bit-identical to CPU f64 at {identical} of {} points",
        cases.len()
    );
    // The kernel does the twin's f64 operations in the twin's order with
    // the same polynomial transcendentals; on lavapipe (what CI runs) every
    // point is bit-identical [80 of 80], the impact oscillator and the
    // non-periodic back-flank point included, and anything else is a bug.
    // Another driver may contract a*b + c into an FMA (1 ulp, 1e-16, which
    // an attracting orbit keeps near 1e-13): there, 1e-12 on the attracting
    // points, and fractions within one sample.
    if gpu.desc.name.contains("llvmpipe") {
        let differ: Vec<&str> = (0..cases.len())
            .filter(|&i| g[i] != c[i])
            .map(|i| cases[i].label.as_str())
            .collect();
        assert!(
            differ.is_empty(),
            "not bit-identical on llvmpipe: {differ:?}"
        );
    }
    let keep: Vec<usize> = (0..cases.len()).filter(|&i| cases[i].attracting).collect();
    let (cases, g, c): (Vec<Case>, Vec<Metrics<f64>>, Vec<Metrics<f64>>) = (
        keep.iter().map(|&i| cases[i].clone()).collect(),
        keep.iter().map(|&i| g[i]).collect(),
        keep.iter().map(|&i| c[i]).collect(),
    );
    let n = REF_WIN.average as f64;
    let t = |tol, cmp| Tol { tol, cmp };
    let tols = [
        t(1e-12, Cmp::Dev),
        t(1e-12, Cmp::Rel(0.0)),
        t(1e-12, Cmp::Dev),
        t(1e-12, Cmp::Rel(0.0)),
        t(1e-12, Cmp::Dev),
        t(1e-12, Cmp::Dev),
        t(1.5 / n, Cmp::Rel(1.0)),
        t(1.5 / n, Cmp::Rel(1.0)),
        t(1e-12, Cmp::Rel(2e-6)),
        t(1e-12, Cmp::Rel(1.0)),
        t(1e-12, Cmp::Rel(1.0)),
        t(1e-12, Cmp::Rel(1.0)),
    ];
    let failures = compare_metrics("GPU f64 vs CPU f64 RK4", &cases, &g, &c, &tols);
    assert!(
        failures.is_empty(),
        "{} failures:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

// ---------------------------------------------------------------------------
// 3. chunking
// ---------------------------------------------------------------------------

/// A small mixed batch: exact and fourier30, every model, both film options,
/// one lane continuing over two speeds (the speed switch then falls inside
/// a dispatch or between dispatches depending on the chunk).
fn mixed_specs() -> Vec<(Physical, Options, Vec<f64>)> {
    let mut films = options(Model::MNF, ContactProfile::Exact);
    films.films = Films::Both;
    films.film_in_contact = true;
    let mut films_f = options(Model::MWF, ContactProfile::Fourier30);
    films_f.films = Films::Both;
    vec![
        (
            physical(0.25),
            options(Model::DNF, ContactProfile::Exact),
            vec![1217.0],
        ),
        (
            physical(0.25),
            options(Model::DWF, ContactProfile::Fourier30),
            vec![4217.0],
        ),
        (
            physical(0.25),
            options(Model::MWF, ContactProfile::Fourier30),
            vec![1613.0, 4217.0],
        ),
        (physical(0.052), films, vec![4217.0]),
        (physical(0.25), films_f, vec![3011.0]),
        (
            physical(0.25),
            options(Model::MWF, ContactProfile::Exact),
            vec![5981.0],
        ),
    ]
}

#[test]
fn chunking_is_invisible() {
    let gpu = open_gpu(false);
    let kernel = Kernel::<f32>::new(&gpu).expect("f32 kernel compiles");
    let ns = 1;
    let (params, speeds) = lanes::<f32>(&mixed_specs(), ns);
    let win = Window {
        discard: 3000,
        average: 2000,
    };
    let max = shader::max_chunk(shader::sample_locked(ns), win.discard + win.average);
    assert!(max > 1);
    // 1: a dispatch per sample; 7: boundaries that fall everywhere in the
    // window and the speed switch (7 divides neither 3000 nor 5000); 250:
    // boundaries exactly at the end of the discard and of each point; max:
    // what a real run uses
    assert!(max >= 250, "max_chunk {max}");
    let mut runs = Vec::new();
    for chunk in [1, 7, 250, max] {
        let t = Instant::now();
        let m = gpu_run(&gpu, &kernel, &params, &speeds, win, ns, chunk);
        eprintln!("chunk {chunk:>4}: {:.2} s", t.elapsed().as_secs_f64());
        assert!(m.iter().all(|m| m.status == STATUS_OK), "{m:?}");
        runs.push((chunk, m));
    }
    // Bit for bit: the state and the running sums stay in the storage buffer
    // in full precision between dispatches, and the blocks of the sums
    // depend on the sample index only, so no chunk size can change a bit.
    for (chunk, m) in &runs[1..] {
        for (row, (a, b)) in m.iter().zip(&runs[0].1).enumerate() {
            assert_eq!(a, b, "row {row}: chunk {chunk} differs from chunk 1");
        }
    }
    // and the runs are what the CPU twin computes
    let c = cpu_run(&params, &speeds, win, ns);
    let same = c.iter().zip(&runs[0].1).filter(|(a, b)| a == b).count();
    eprintln!(
        "{same} of {} rows bit-identical to the CPU f32 twin",
        c.len()
    );
    for (row, (g, c)) in runs[0].1.iter().zip(&c).enumerate() {
        if let Some(d) = twin_difference(&gpu, g, c) {
            panic!("row {row}: {d}");
        }
    }
}

// ---------------------------------------------------------------------------
// 4. the loop cap
// ---------------------------------------------------------------------------

/// Lavapipe stops an invocation silently after 65,535 loop iterations
/// (GPU-NOTES.md). A lane of 80,000 samples at one substep needs 80,000 RK4
/// steps, beyond what one invocation could do, so it is only right if the
/// runner splits it into dispatches that each stay under the cap; had it not,
/// the lane would be short by thousands of samples and its RDTE/ODTE (or its
/// status) would be far off the CPU's.
#[test]
fn runs_beyond_the_loop_cap() {
    let gpu = open_gpu(false);
    let kernel = Kernel::<f32>::new(&gpu).expect("f32 kernel compiles");
    let ns = 1;
    let specs: Vec<_> = mixed_specs()
        .into_iter()
        .map(|(phys, mut opt, rpm)| {
            opt.profile = ContactProfile::Exact;
            (phys, opt, rpm)
        })
        .collect();
    let (params, speeds) = lanes::<f32>(&specs, ns);
    let win = Window {
        discard: 70_000,
        average: 10_000,
    };
    let chunk = shader::max_chunk(shader::sample_locked(ns), win.discard + win.average);
    let total_steps = (win.discard + win.average) as u64 * ns as u64;
    assert!(total_steps > shader::LOOP_CAP);
    let t = Instant::now();
    let g = gpu_run(&gpu, &kernel, &params, &speeds, win, ns, chunk);
    eprintln!(
        "{} lanes, {total_steps} steps each (in dispatches of {chunk} samples) in {:.1} s",
        params.len(),
        t.elapsed().as_secs_f64()
    );
    let c = cpu_run(&params, &speeds, win, ns);
    let mut worst = (0.0f64, 0.0f64);
    for (row, (g, c)) in g.iter().zip(&c).enumerate() {
        assert_eq!((g.status, c.status), (STATUS_OK, STATUS_OK), "row {row}");
        let (r, o) = (
            rel(g.rdte as f64, c.rdte as f64, 0.0),
            rel(g.odte as f64, c.odte as f64, 0.0),
        );
        worst = (worst.0.max(r), worst.1.max(o));
        // the twin's rounding and nothing else, while a run cut short by
        // the cap is off by percent (or unfinished)
        if let Some(d) = twin_difference(&gpu, g, c) {
            panic!("row {row}: {d}");
        }
    }
    let same = g.iter().zip(&c).filter(|(a, b)| a == b).count();
    eprintln!(
        "vs CPU f32 RK4: worst RDTE {:.2e}, ODTE {:.2e}; {same} of {} rows bit-identical",
        worst.0,
        worst.1,
        g.len()
    );
}

/// The runner's count against the driver's: a dispatch whose samples cost
/// more loop iterations than the cap, by the runner's own count, must be
/// cut short on this adapter, and the lane then comes back unfinished
/// (STATUS_NOT_RUN, which the engine turns into an error, never a row).
/// Over the cap by as little as 2% for several substeps and both profiles:
/// were the runner's per-sample count too high (chunks smaller than they
/// could be) by more than that, these dispatches would complete; too low,
/// and `one_full_chunk_completes` fails. (`max_chunk` keeps under
/// LOOP_BUDGET, 8% below the cap.) Needs the software adapter: a real GPU
/// has no cap, and under CI=true anything else is an error.
#[test]
fn the_cap_is_where_the_runner_counts_it() {
    let mut gpu = open_gpu(false);
    let sw = software(&gpu);
    // chunks past the budget let through (GEARLUBE_UNSAFE_CHUNK in the CLI)
    gpu.unsafe_chunk = true;
    let kernel = Kernel::<f32>::new(&gpu).expect("f32 kernel compiles");
    let mut failures = vec![];
    // (a real GPU has no cap to find: nothing to measure there)
    let profiles = if sw {
        vec![ContactProfile::Exact, ContactProfile::Fourier30]
    } else {
        eprintln!("{} has no loop cap to find", gpu.desc.name);
        vec![]
    };
    for profile in profiles {
        for ns in [1u32, 2, 5] {
            let per = shader::loop_iterations_per_sample(shader::sample_locked(ns));
            // one point of exactly the chunk: one segment, every sample averaged
            let over = ((shader::LOOP_CAP as f64 * 1.02) / per as f64).ceil() as u32;
            assert!(
                shader::loop_iterations(over, shader::sample_locked(ns), over) > shader::LOOP_CAP
            );
            let spec = vec![(physical(0.25), options(Model::MWF, profile), vec![3011.0])];
            let (params, speeds) = lanes::<f32>(&spec, ns);
            let win = Window {
                discard: 0,
                average: over,
            };
            let g = gpu_run(&gpu, &kernel, &params, &speeds, win, ns, over);
            eprintln!(
                "{profile:?} substeps {ns}: one dispatch of {over} samples (~{} loop iterations counted, cap {}): status {}",
                shader::loop_iterations(over, shader::sample_locked(ns), over),
                shader::LOOP_CAP,
                g[0].status
            );
            if g[0].status != STATUS_NOT_RUN {
                failures.push(format!(
                    "{profile:?} substeps {ns}: a dispatch 2% over the cap completed (status {})",
                    g[0].status
                ));
            }
        }
    }
    assert!(
        failures.is_empty(),
        "the driver counts fewer loop iterations than the runner budgets:\n{}",
        failures.join("\n")
    );
}

/// ... and in fact: one dispatch of max_chunk samples, the most loop
/// iterations the runner will ever put in one invocation, completes on this
/// adapter and agrees with the CPU, for several substeps, both profiles, and
/// both one long operating point and many short ones (each of which adds
/// segments to the kernel's loop). (Checked to fail with the kernel's first
/// count, 1 + substeps per sample, which lavapipe exceeds at 1, 2, 3 and 5
/// substeps of the exact profile: those rows come back unwritten.)
#[test]
fn one_full_chunk_completes() {
    let gpu = open_gpu(false);
    let kernel = Kernel::<f32>::new(&gpu).expect("f32 kernel compiles");
    let mut failures = Vec::new();
    for profile in [ContactProfile::Exact, ContactProfile::Fourier30] {
        for ns in [1u32, 2, 3, 5, 10] {
            for short in [false, true] {
                // A lane that ends inside the first dispatch: an invocation
                // cut short by the cap leaves its last row unwritten (status
                // 0), or, cut inside a sample, wrong. (A lane needing a
                // second dispatch would have a cut at a sample boundary
                // healed by it, unseen.) Every sample is averaged, the most
                // a sample can cost (the forces once more at each).
                // long: one operating point of exactly the chunk;
                // short: ~40 points (the lane runs floor(chunk / window)
                // windows, all but < 1 window of the chunk).
                let (win, speeds_n, chunk) = if short {
                    let first = shader::max_chunk(shader::sample_locked(ns), 1_000_000);
                    let spp = (first / 40).max(2);
                    let chunk = shader::max_chunk(shader::sample_locked(ns), spp);
                    let win = Window {
                        discard: spp / 2,
                        average: spp - spp / 2,
                    };
                    (win, (chunk / spp).max(1) as usize, chunk)
                } else {
                    let c0 = shader::max_chunk(shader::sample_locked(ns), 1_000_000);
                    let chunk = shader::max_chunk(shader::sample_locked(ns), c0);
                    let win = Window {
                        discard: 0,
                        average: chunk,
                    };
                    (win, 1, chunk)
                };
                assert!(chunk >= 2, "substeps {ns} {profile:?}: chunk {chunk}");
                let rpms: Vec<f64> = (0..speeds_n)
                    .map(|k| [4217.0, 1613.0, 3011.0][k % 3])
                    .collect();
                let spec = vec![(physical(0.25), options(Model::MWF, profile), rpms)];
                let (params, speeds) = lanes::<f32>(&spec, ns);
                let spp = win.discard + win.average;
                let run_samples = speeds_n as u32 * spp;
                let g = gpu_run(&gpu, &kernel, &params, &speeds, win, ns, chunk);
                let c = cpu_run(&params, &speeds, win, ns);
                let iters =
                    shader::loop_iterations(run_samples.min(chunk), shader::sample_locked(ns), spp);
                let mut worst = (0.0f64, 0.0f64);
                let mut bad = false;
                for (g, c) in g.iter().zip(&c) {
                    let (r, o) = (
                        rel(g.rdte as f64, c.rdte as f64, 0.0),
                        rel(g.odte as f64, c.odte as f64, 0.0),
                    );
                    worst = (worst.0.max(r), worst.1.max(o));
                    bad |= g.status != STATUS_OK || twin_difference(&gpu, g, c).is_some();
                }
                eprintln!(
                    "{profile:?} substeps {ns:>2}, {speeds_n:>2} x {spp:>5} samples in a dispatch of \
                     {chunk:>5} (~{iters} loop iterations counted): statuses {:?}, worst RDTE \
                     {:.1e}, ODTE {:.1e} vs CPU f32",
                    {
                        let mut st: Vec<u32> = g.iter().map(|m| m.status).collect();
                        st.dedup();
                        st
                    },
                    worst.0,
                    worst.1
                );
                assert!(run_samples <= chunk && run_samples > chunk.saturating_sub(spp));
                if bad {
                    failures.push(format!(
                        "{profile:?} substeps {ns}, {speeds_n} x {spp}: GPU {:?}\n  CPU {:?}",
                        g.last(),
                        c.last()
                    ));
                }
            }
        }
    }
    assert!(
        failures.is_empty(),
        "dispatches of max_chunk samples stopped short or went wrong:\n{}",
        failures.join("\n")
    );
}

/// The counted budget (`Budget::Counted`): the kernel counts its SIMD
/// group's loop iterations with `subgroupMax`, the refinement of a located
/// leg's crossing is a loop, and a dispatch ends at the sample after which
/// one more could pass the budget. 24 lanes of every model over 1000–6000
/// rpm, so the lanes of one SIMD group take different legs (impacts, film
/// sub-legs, none), each six points of 3000 + 3000 samples (twelve
/// segments, over which the lanes' counts drift apart) of 2 substeps with
/// contact located: at least 72,000 legs a lane, past the cap, all asked
/// of one dispatch. Checked:
///
/// - every row finishes, bit for bit the rows of the chunked kernel (the
///   refinement unrolled, 697 samples a dispatch: every sample's worst
///   case), in a tenth of its dispatches or fewer: the two refinements
///   take the same iterations, and the count ends dispatches in time;
/// - with the budget raised 10% past the cap, the driver cuts a dispatch
///   and rows come back unfinished: the count follows the driver's to
///   within 10%, so the first part is a check of it.
///
/// Measured when it was built: 4 dispatches against 63–64. With
/// `group_max` a lane's own count, or with the refinement loops left out
/// of the count, the counted run comes back with unfinished rows (one
/// dispatch, cut by the driver): a light lane goes on while the group's
/// count is already the heaviest lane's, or the refinements' iterations
/// pass the cap unseen. On an adapter without subgroup operations (GL)
/// there is no counted budget to check: it says so, and under CI=true (or
/// GEARLUBE_REQUIRE_GPU=1) the software Vulkan adapter, which has them, is
/// required.
#[test]
fn a_counted_dispatch_ends_itself_under_the_cap() {
    let mut gpu = open_gpu(false);
    let sw = software(&gpu);
    if gpu_required() {
        assert!(
            gpu.subgroups,
            "{} ({}) offers no subgroup operations",
            gpu.desc.name, gpu.desc.backend
        );
    }
    if !gpu.subgroups {
        eprintln!(
            "{} has no subgroup operations: no counted budget",
            gpu.desc.name
        );
        return;
    }
    let ns = 2;
    let models = [Model::DNF, Model::DWF, Model::MNF, Model::MWF];
    let specs: Vec<_> = (0..24)
        .map(|k| {
            let rpms = (0..6)
                .map(|j| 1000.0 + 5000.0 * ((k * 7 + j * 5) % 24) as f64 / 23.0)
                .collect();
            (
                physical(0.25),
                options(models[k % 4], ContactProfile::Exact),
                rpms,
            )
        })
        .collect();
    let (params, speeds) = lanes::<f32>(&specs, ns);
    let win = Window {
        discard: 3_000,
        average: 3_000,
    };
    let spp = win.discard + win.average;
    let all = 6 * spp;
    let counted_kernel = Kernel::<f32>::new(&gpu).expect("f32 kernel compiles");
    let t = Instant::now();
    let rest = vec![Start::<f32>::default(); params.len()];
    let lanes = (&params[..], &speeds[..], &rest[..]);
    let located = ContactEvents::Located;
    let out = sample_locked_batch(&gpu, &counted_kernel, lanes, win, ns, all, located);
    let (counted, counted_n) = (out.metrics, out.dispatches);
    let counted_s = t.elapsed().as_secs_f64();
    gpu.subgroups = false;
    let chunked_kernel = Kernel::<f32>::new(&gpu).expect("f32 kernel compiles");
    let shape = shader::LoopShape {
        substeps: ns,
        mesh_cuts: None,
        located: true,
    };
    let chunk = shader::max_chunk(shape, spp);
    let t = Instant::now();
    let out = sample_locked_batch(&gpu, &chunked_kernel, lanes, win, ns, chunk, located);
    let (chunked, chunked_n) = (out.metrics, out.dispatches);
    eprintln!(
        "{} lanes x {all} samples: counted {counted_n} dispatches in {counted_s:.1} s, chunked ({chunk} samples) {chunked_n} in {:.1} s",
        params.len(),
        t.elapsed().as_secs_f64()
    );
    assert!(
        chunked.iter().all(|m| m.status == STATUS_OK),
        "chunked: {chunked:?}"
    );
    for (row, (a, b)) in counted.iter().zip(&chunked).enumerate() {
        assert_eq!(
            a, b,
            "row {row}: the counted budget's row differs from the chunked one's"
        );
    }
    assert!(
        counted_n * 10 <= chunked_n,
        "counted: {counted_n} dispatches, chunked: {chunked_n}"
    );
    if !sw {
        eprintln!("{} has no loop cap to pass", gpu.desc.name);
        return;
    }
    gpu.subgroups = true;
    gpu.loop_budget = (shader::LOOP_CAP as f64 * 1.1) as u32;
    let over = sample_locked_batch(&gpu, &counted_kernel, lanes, win, ns, all, located).metrics;
    let cut = over.iter().filter(|m| m.status == STATUS_NOT_RUN).count();
    assert!(
        cut > 0,
        "a budget 10% past the cap ({}) let every dispatch finish: the kernel counts more loop iterations than the driver",
        gpu.loop_budget
    );
}

// ---------------------------------------------------------------------------
// 5. divergence
// ---------------------------------------------------------------------------

/// A lane that blows up is reported as diverged, at the sample where it did,
/// and changes nothing for the other lanes of its batch.
///
/// MNF with η = 1e4 Pa s (40,000x the reference): the film damping at the
/// first separation is ~1e3 times past RK4's stability limit at one substep
/// (MODEL.md §8), so the lane explodes within a few samples of leaving
/// contact. At 4217 rpm the teeth first separate near sample 70; the second
/// lane runs 1000 rpm first (the teeth never separate there: stable) and
/// diverges in its second operating point, leaving the third not run.
#[test]
fn divergence_is_reported_and_contained() {
    let gpu = open_gpu(false);
    let kernel = Kernel::<f32>::new(&gpu).expect("f32 kernel compiles");
    let ns = 1;
    let win = Window {
        discard: 3000,
        average: 2000,
    };
    let stable = mixed_specs();
    let wild = options(Model::MNF, ContactProfile::Exact);
    let diverging = [
        (physical(1e4), wild, vec![4217.0, 1217.0]),
        (physical(1e4), wild, vec![1000.0, 4217.0, 1217.0]),
    ];
    // the diverging lanes between the stable ones
    let mut all = Vec::new();
    let mut is_wild = Vec::new();
    for (k, s) in stable.iter().enumerate() {
        all.push(s.clone());
        is_wild.push(false);
        if k < diverging.len() {
            all.push(diverging[k].clone());
            is_wild.push(true);
        }
    }
    let (p_all, s_all) = lanes::<f32>(&all, ns);
    let (p_stable, s_stable) = lanes::<f32>(&stable, ns);
    let spp = win.discard + win.average;
    let chunk = shader::max_chunk(shader::sample_locked(ns), spp);
    assert_eq!(chunk, shader::max_chunk(shader::sample_locked(ns), spp));
    let g_all = gpu_run(&gpu, &kernel, &p_all, &s_all, win, ns, chunk);
    let g_stable = gpu_run(&gpu, &kernel, &p_stable, &s_stable, win, ns, chunk);
    let c_all = cpu_run(&p_all, &s_all, win, ns);

    let mut next_stable = 0;
    for (lane, p) in p_all.iter().enumerate() {
        let rows = p.out_first as usize..(p.out_first + p.speed_count) as usize;
        if is_wild[lane] {
            let (g, c) = (&g_all[rows.clone()], &c_all[rows]);
            eprintln!(
                "diverging lane {lane}: GPU (status, sample) {:?}, CPU f32 twin {:?}",
                g.iter()
                    .map(|m| (m.status, m.diverged_sample))
                    .collect::<Vec<_>>(),
                c.iter()
                    .map(|m| (m.status, m.diverged_sample))
                    .collect::<Vec<_>>()
            );
            let k = g
                .iter()
                .position(|m| m.status == STATUS_DIVERGED)
                .expect("the lane diverges on the GPU");
            assert!(
                g[k].diverged_sample > 0 && g[k].diverged_sample <= win.discard + win.average,
                "{:?}",
                g[k]
            );
            // the points before it completed, the ones after were not run
            assert!(g[..k].iter().all(|m| m.status == STATUS_OK), "{g:?}");
            assert!(
                g[k + 1..].iter().all(|m| m.status == STATUS_NOT_RUN),
                "{g:?}"
            );
            // the CPU twin diverges at the same point; at the same sample up
            // to the rounding that decides in which sample |e| first passes
            // the bound while it grows by orders of magnitude per sample
            assert_eq!(c[k].status, STATUS_DIVERGED, "{c:?}");
            assert!(
                g[k].diverged_sample.abs_diff(c[k].diverged_sample) <= 2,
                "GPU diverged at sample {}, CPU at {}",
                g[k].diverged_sample,
                c[k].diverged_sample
            );
        } else {
            let q = &p_stable[next_stable];
            let g_ref = &g_stable[q.out_first as usize..(q.out_first + q.speed_count) as usize];
            // each invocation reads and writes only its own lane
            assert_eq!(
                &g_all[rows], g_ref,
                "stable lane {lane} changed by a diverging neighbour"
            );
            assert!(g_ref.iter().all(|m| m.status == STATUS_OK));
            next_stable += 1;
        }
    }
}
