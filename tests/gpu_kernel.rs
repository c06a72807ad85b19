//! The WGSL kernel against its CPU twin, on whatever adapter `Gpu::open`
//! picks (Mesa's lavapipe where the test command installs it). These tests
//! fail, saying why, when no adapter is there (never a silent pass).
//!
//! 1. `probe` (forces at given states) term by term against `physics::forces`;
//! 2. whole runs of the reference points, f32 and f64, against CPU f64 RK4;
//! 3. chunking (samples per dispatch) changes nothing;
//! 4. runs far longer than lavapipe's 65,535-iteration loop cap, and the
//!    loop budget at every chunk size the runner allows;
//! 5. a diverging lane is reported and leaves the others untouched.

mod common;

use common::*;
use gearlube_gpu::gpu::layout::Probe;
use gearlube_gpu::gpu::{Batch, Gpu, Kernel, probe, run_batch, shader};
use gearlube_gpu::model::physics::{self, CONTACT_APART, CONTACT_BACK, CONTACT_DRIVE, Forces};
use gearlube_gpu::model::*;
use gearlube_gpu::solver::reduce::{METRIC_NAMES, STATUS_DIVERGED, STATUS_NOT_RUN, STATUS_OK};
use gearlube_gpu::solver::rk4::Rk4;
use gearlube_gpu::solver::{Metrics, Start, Window, run_lane};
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
            start: &start,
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
        let mut rk4 = Rk4::new(DT, substeps);
        let (m, _) = run_lane(p, sp, win, &mut rk4, Start::default(), |_| {});
        out[p.out_first as usize..p.out_first as usize + m.len()].copy_from_slice(&m);
    }
    out
}

fn has_fourier<R: Real>(params: &[Params<R>]) -> bool {
    params.iter().any(|p| p.flags & physics::FLAG_FOURIER != 0)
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
    // 1e-5: the kernel runs the twin's operations in the twin's order, so
    // only the driver's freedom to contract a*b + c into an FMA (Vulkan
    // allows it) separates them: one or two f32 roundings (6e-8 each) per
    // term, amplified at most by the cancellation that the scales absorb.
    // Measured ~1e-7 at worst; a wrong term or operand is >= 1e-3.
    for k in 0..10 {
        let (r, i) = worst32[k];
        assert!(
            r <= 1e-5,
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
    // 1e-12: the same f64 operations in the same order with the same
    // polynomials; an FMA contraction is one f64 rounding (1.1e-16) per
    // term, amplified by the cancellation the scales absorb. 1e-12 leaves
    // ~1e4 of room and still catches an f32 constant or operation slipping
    // into the f64 kernel (~1e-7).
    for k in 0..10 {
        let (r, i) = worst[k];
        assert!(
            r <= 1e-12,
            "{}: {r:.2e} at probe {i} {:?} ({})",
            FORCE_NAMES[k],
            probes[i],
            REGIONS[region_of[i]]
        );
    }
}

// ---------------------------------------------------------------------------
// 2. the reference points end to end
// ---------------------------------------------------------------------------

/// The window of tests/data/reference_points.json.
const REF_WIN: Window = Window {
    discard: 100_000,
    average: 20_000,
};

fn ref_specs(sel: &[RefPoint]) -> Vec<(Physical, Options, Vec<f64>)> {
    sel.iter()
        .map(|pt| {
            (
                physical(pt.viscosity),
                options(pt.model, pt.profile),
                vec![pt.rpm],
            )
        })
        .collect()
}

/// CPU f64 RK4 of every reference point with the point's substeps, in the
/// file's order: computed once (both CPU cores), shared by the f32 and f64
/// GPU tests.
fn cpu_reference() -> &'static [Metrics<f64>] {
    static CELL: OnceLock<Vec<Metrics<f64>>> = OnceLock::new();
    CELL.get_or_init(|| {
        let t = Instant::now();
        let pts = reference_points();
        let out: Vec<Metrics<f64>> = pts
            .par_iter()
            .map(|pt| {
                let (p, s) = lanes::<f64>(&ref_specs(std::slice::from_ref(pt)), pt.substeps);
                cpu_run(&p, &s, REF_WIN, pt.substeps)[0]
            })
            .collect();
        eprintln!(
            "CPU f64 RK4 of {} reference points: {:.1} s",
            pts.len(),
            t.elapsed().as_secs_f64()
        );
        out
    })
}

/// The reference points on the GPU, one batch per substeps value (as
/// examples/gpucheck.rs does), results in the file's order.
fn gpu_reference<R: Real>(gpu: &Gpu) -> Vec<Metrics<R>> {
    let kernel = Kernel::<R>::new(gpu).expect("kernel compiles");
    let pts = reference_points();
    assert_eq!(pts.len(), 72, "tests/data/reference_points.json changed");
    let mut out = vec![Metrics::<R>::default(); pts.len()];
    let mut substeps: Vec<u32> = pts.iter().map(|p| p.substeps).collect();
    substeps.sort();
    substeps.dedup();
    for ns in substeps {
        let idx: Vec<usize> = (0..pts.len()).filter(|&i| pts[i].substeps == ns).collect();
        let sel: Vec<RefPoint> = idx.iter().map(|&i| pts[i].clone()).collect();
        let (params, speeds) = lanes::<R>(&ref_specs(&sel), ns);
        let chunk = shader::max_chunk(ns, has_fourier(&params), REF_WIN.discard + REF_WIN.average);
        let t = Instant::now();
        let m = gpu_run(gpu, &kernel, &params, &speeds, REF_WIN, ns, chunk);
        eprintln!(
            "GPU {} substeps {ns}: {} points in {:.1} s",
            R::WGSL,
            sel.len(),
            t.elapsed().as_secs_f64()
        );
        for (k, &i) in idx.iter().enumerate() {
            out[i] = m[k];
        }
    }
    out
}

/// Tolerance of one metric: |gpu - cpu| / max(|cpu|, scale) <= tol.
struct Tol {
    tol: f64,
    scale: f64,
}

/// Compares every metric of every point, prints the worst case of each, and
/// returns the failures.
fn compare_metrics<R: Real>(
    what: &str,
    pts: &[RefPoint],
    gpu: &[Metrics<R>],
    cpu: &[Metrics<f64>],
    tols: &[Tol; 12],
) -> Vec<String> {
    let mut failures = Vec::new();
    let mut worst = [(0.0f64, 0usize); 12];
    for i in 0..pts.len() {
        if gpu[i].status != STATUS_OK || cpu[i].status != STATUS_OK {
            failures.push(format!(
                "{}: status GPU {} CPU {}",
                pts[i].label(),
                gpu[i].status,
                cpu[i].status
            ));
            continue;
        }
        let (g, c) = (
            gpu[i].reals().map(|x| x.f64()),
            cpu[i].reals().map(|x| x.f64()),
        );
        for k in 0..12 {
            let r = rel(g[k], c[k], tols[k].scale);
            if r > worst[k].0 || r.is_nan() {
                worst[k] = (r, i);
            }
            if r.is_nan() || r > tols[k].tol {
                failures.push(format!(
                    "{}: {} GPU {:e} CPU {:e}: {r:.2e} > {:.1e}",
                    pts[i].label(),
                    METRIC_NAMES[k],
                    g[k],
                    c[k],
                    tols[k].tol
                ));
            }
        }
    }
    let mut rep = format!(
        "{what}: worst |gpu - cpu| / max(|cpu|, scale) over {} points\n",
        pts.len()
    );
    for k in 0..12 {
        let (r, i) = worst[k];
        writeln!(
            rep,
            "  {:>22}: {:.2e} (tolerance {:.1e}) at {}",
            METRIC_NAMES[k],
            r,
            tols[k].tol,
            pts[i].label()
        )
        .unwrap();
    }
    eprint!("{rep}");
    failures
}

#[test]
fn reference_points_gpu_f32_vs_cpu_f64() {
    let gpu = open_gpu(false);
    let g = gpu_reference::<f32>(&gpu);
    let c = cpu_reference();
    let pts = reference_points();
    let n = REF_WIN.average as f64;
    let h_min = Physical::default().roughness;
    // Both sides integrate the same RK4 with the same substeps from the same
    // start, so what separates them is f32 rounding alone (in the state, the
    // forces and the streamed sums; measured worst cases in brackets, on
    // lavapipe, Mesa 22.3.6).
    let tols = [
        // RDTE: the acceptance bound [8e-8]
        Tol {
            tol: 1e-5,
            scale: 0.0,
        },
        // ODTE: the acceptance bound, the size of RK4's own error against an
        // accurate solver (MODEL.md §8) [5e-7]
        Tol {
            tol: 2e-3,
            scale: 0.0,
        },
        // mean DTE: carries RDTE (RDTE² = mean² + var, var ~1e-4 mean²) [4e-8]
        Tol {
            tol: 1e-5,
            scale: 0.0,
        },
        // std of DTE, ~2-4 um: from sums of e and e² in deviations, blocked
        // by 256, so f32 rounding of the sums is bounded by
        // (256 + n/256) eps ~ 2e-5; no cancellation (mean deviation << std).
        // 1e-4 is 5x that bound [5e-7]
        Tol {
            tol: 1e-4,
            scale: 0.0,
        },
        // min / max DTE: one sample each, b + δ_s + e with e good to a few
        // f32 ulps of the deviation (~1e-12 m of 2e-4 m) [6e-8]
        Tol {
            tol: 1e-5,
            scale: 0.0,
        },
        Tol {
            tol: 1e-5,
            scale: 0.0,
        },
        // separated / back-contact fraction: counts; a sample whose |DTE|
        // lies within the f32-f64 trajectory difference (~1e-11 m) of b can
        // land on the other side. Allowed: 3 samples of the 20,000, i.e. an
        // absolute 1.5e-4 (scale 1 makes the bound absolute) [identical
        // counts; the f32 fraction is count/n rounded to f32, ~4e-9]
        Tol {
            tol: 3.0 / n,
            scale: 1.0,
        },
        Tol {
            tol: 3.0 / n,
            scale: 1.0,
        },
        // minimum film: 0 whenever the flanks touch (all 72 points do); an
        // absolute floor of h_min, and 1e-4 of it is ~4e2 f32 ulps of the
        // gap [exactly 0 on both sides]
        Tol {
            tol: 1e-4,
            scale: h_min,
        },
        // peak forces and torque: one sample each, F_en = k δ + c v at the
        // deepest mesh (δ ~ 1.3e-5 m), so a DTE difference of ~1e-11 m is
        // ~1e-6 of it; the film peak goes as x^(-3/2) of a gap >= h_min. 1e-4
        // leaves ~100x over the measured, far below what a wrong term would
        // make (>= 1e-3). Scale 1 N only avoids 0/0 for models without film.
        // [6.5e-7, 8.0e-7, 6.6e-7]
        Tol {
            tol: 1e-4,
            scale: 1.0,
        },
        Tol {
            tol: 1e-4,
            scale: 1.0,
        },
        Tol {
            tol: 1e-4,
            scale: 1.0,
        },
    ];
    let failures = compare_metrics("GPU f32 vs CPU f64 RK4", &pts, &g, c, &tols);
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
    let g = gpu_reference::<f64>(&gpu);
    let c = cpu_reference();
    let pts = reference_points();
    let identical = (0..pts.len()).filter(|&i| g[i] == c[i]).count();
    eprintln!(
        "GPU f64 Metrics bit-identical to CPU f64 at {identical} of {} points",
        pts.len()
    );
    let n = REF_WIN.average as f64;
    let h_min = Physical::default().roughness;
    // RDTE to 1e-9: the acceptance bound. The kernel does the twin's f64
    // operations in the twin's order with the same polynomial
    // transcendentals, so anything beyond a contraction into FMA (1 ulp,
    // 1e-16, on a stable orbit staying ~1e-13) is a bug; 1e-9 is also used
    // for the other real metrics. Fractions as for f32 (3 samples). [all 0:
    // bit-identical on lavapipe today]
    let t = |tol, scale| Tol { tol, scale };
    let tols = [
        t(1e-9, 0.0),
        t(1e-9, 0.0),
        t(1e-9, 0.0),
        t(1e-9, 0.0),
        t(1e-9, 0.0),
        t(1e-9, 0.0),
        t(3.0 / n, 1.0),
        t(3.0 / n, 1.0),
        t(1e-9, h_min),
        t(1e-9, 1.0),
        t(1e-9, 1.0),
        t(1e-9, 1.0),
    ];
    let failures = compare_metrics("GPU f64 vs CPU f64 RK4", &pts, &g, c, &tols);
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
    let max = shader::max_chunk(ns, has_fourier(&params), win.discard + win.average);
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
        // rounding-level agreement, as in `runs_beyond_the_loop_cap`
        assert!(
            rel(g.rdte as f64, c.rdte as f64, 0.0) <= 1e-6,
            "row {row}: {g:?} vs {c:?}"
        );
        assert!(
            rel(g.odte as f64, c.odte as f64, 0.0) <= 1e-5,
            "row {row}: {g:?} vs {c:?}"
        );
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
    let chunk = shader::max_chunk(ns, false, win.discard + win.average);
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
        // The CPU twin does the same f32 operations in the same order; the
        // driver may contract a*b + c into FMAs (probe test: ~1e-7 in the
        // friction terms), and on these stable periodic orbits such
        // roundings do not grow. f32 vs f64 on the reference points differ
        // by <= 8e-8 (RDTE) and 5e-7 (ODTE); the bounds are ~10x that, while
        // a run cut short by the cap is off by percent.
        assert!(
            r <= 1e-6,
            "row {row}: RDTE GPU {:e} CPU {:e}",
            g.rdte,
            c.rdte
        );
        assert!(
            o <= 1e-5,
            "row {row}: ODTE GPU {:e} CPU {:e}",
            g.odte,
            c.odte
        );
        let n = win.average as f64;
        assert!(
            (g.separated_fraction - c.separated_fraction).abs() as f64 <= 3.0 / n,
            "row {row}: separated fraction GPU {} CPU {}",
            g.separated_fraction,
            c.separated_fraction
        );
    }
    let same = g.iter().zip(&c).filter(|(a, b)| a == b).count();
    eprintln!(
        "vs CPU f32 RK4: worst RDTE {:.2e}, ODTE {:.2e}; {same} of {} rows bit-identical",
        worst.0,
        worst.1,
        g.len()
    );
}

/// Samples per operating point (discard + average) for the budget checks:
/// from windows so short that every few samples start a new segment of the
/// kernel's loop up to the reference window.
const WINDOWS: [u32; 7] = [2, 7, 50, 1000, 5000, 30_000, 120_000];

/// The budget: no chunk the runner accepts may cost more loop iterations
/// than the cap, for any substeps, either profile and any window, by the
/// runner's own count...
#[test]
fn loop_budget_respects_the_cap() {
    for fourier in [false, true] {
        for ns in 1..=64 {
            for spp in WINDOWS {
                let c = shader::max_chunk(ns, fourier, spp);
                let per = shader::loop_iterations_per_sample(ns, fourier);
                let what = format!("substeps {ns}, fourier {fourier}, {spp} samples per point");
                assert!(
                    c as u64 * per <= shader::LOOP_CAP,
                    "{what}: {c} samples x {per} iterations > {}",
                    shader::LOOP_CAP
                );
                let total = shader::loop_iterations(c, ns, fourier, spp);
                assert!(
                    total <= shader::LOOP_CAP,
                    "{what}: a chunk of {c} costs {total} iterations"
                );
                // and a chunk is offered whenever one sample fits
                if shader::loop_iterations(1, ns, fourier, spp) <= shader::LOOP_BUDGET {
                    assert!(c >= 1, "{what}: no chunk offered");
                }
            }
        }
    }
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
        let fourier = profile == ContactProfile::Fourier30;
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
                    let first = shader::max_chunk(ns, fourier, 1_000_000);
                    let spp = (first / 40).max(2);
                    let chunk = shader::max_chunk(ns, fourier, spp);
                    let win = Window {
                        discard: spp / 2,
                        average: spp - spp / 2,
                    };
                    (win, (chunk / spp).max(1) as usize, chunk)
                } else {
                    let c0 = shader::max_chunk(ns, fourier, 1_000_000);
                    let chunk = shader::max_chunk(ns, fourier, c0);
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
                let iters = shader::loop_iterations(run_samples.min(chunk), ns, fourier, spp);
                let mut worst = (0.0f64, 0.0f64);
                let mut bad = false;
                for (g, c) in g.iter().zip(&c) {
                    let (r, o) = (
                        rel(g.rdte as f64, c.rdte as f64, 0.0),
                        rel(g.odte as f64, c.odte as f64, 0.0),
                    );
                    worst = (worst.0.max(r), worst.1.max(o));
                    // rounding-level agreement, as in `runs_beyond_the_loop_cap`
                    bad |= g.status != STATUS_OK || !(r <= 1e-6 && o <= 1e-5);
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
    let chunk = shader::max_chunk(ns, has_fourier(&p_all), spp);
    assert_eq!(chunk, shader::max_chunk(ns, has_fourier(&p_stable), spp));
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
