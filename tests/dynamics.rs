//! The kind of motion (MODEL.md §10): mesh-locked stepping, Poincaré
//! sections, period, mesh-order amplitudes, on the CPU twins and the GPU.
//!
//! 1. in permanent contact, mesh-locked sections repeat to rounding
//!    (period 1) in f64 on both sides and in f32 on the GPU, where
//!    sample-locked ones jitter by a fraction of a micrometre;
//! 2. mesh-locked RK4 is closer to the RK45 reference than sample-locked;
//! 3. the order accumulators return a known multi-sine's amplitudes, on both
//!    backends, and GPU f32 agrees with CPU f64 on periodic points;
//! 4. GPU mesh-locked runs are the CPU twin's (bit for bit on llvmpipe) and
//!    no chunk size changes a new column, past the loop cap too.

// `!(x <= tol)` is how these tests say "beyond the tolerance, or NaN".
#![allow(clippy::neg_cmp_op_on_partial_ord)]

mod common;

use common::*;
use gearlube_gpu::config::{Precision, Simulation, Substeps};
use gearlube_gpu::engine::{Row, execute};
use gearlube_gpu::gpu::Gpu;
use gearlube_gpu::model::*;
use gearlube_gpu::schedule::Lane;
use gearlube_gpu::solver::rk45::{DEFAULT_RTOL, Rk45};
use gearlube_gpu::solver::{Start, Window, run_lane};
use gearlube_gpu::stepping::{ContactEvents, Stepping};
use rayon::prelude::*;
use std::sync::OnceLock;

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

/// Twelve points in permanent contact where a cycle is not a whole number
/// of samples (1217, 3011, 6011 rpm; 49.3, 19.9, 9.98 samples per cycle),
/// every model.
fn contact_points() -> Vec<Lane> {
    let mut v = vec![];
    for m in Model::ALL {
        for rpm in [1217.0, 3011.0, 6011.0] {
            v.push(lane(m, rpm));
        }
    }
    v
}

fn sim(stepping: Stepping, precision: Precision) -> Simulation {
    Simulation {
        stepping,
        precision,
        keep_sections: true,
        ..Default::default()
    }
}

fn run(lanes: &[Lane], s: &Simulation, gpu: Option<&Gpu>) -> Vec<Row> {
    let out = execute(lanes, s, gpu, &|_, _| {}, &|| false).expect("run");
    out.rows.into_iter().map(|mut r| r.remove(0)).collect()
}

fn gpu32() -> &'static Gpu {
    static G: OnceLock<Gpu> = OnceLock::new();
    G.get_or_init(|| open_gpu(false))
}

fn gpu64() -> &'static Gpu {
    static G: OnceLock<Gpu> = OnceLock::new();
    G.get_or_init(|| open_gpu(true))
}

fn label(l: &Lane) -> String {
    format!("{} {} rpm", l.opt.model.name(), l.speeds[0])
}

// ---------------------------------------------------------------------------
// 1. sections in permanent contact
// ---------------------------------------------------------------------------

#[test]
fn mesh_locked_sections_repeat_where_sample_locked_ones_jitter() {
    let lanes = contact_points();
    let cpu_m = run(&lanes, &sim(Stepping::MeshLocked, Precision::F64), None);
    let cpu_s = run(&lanes, &sim(Stepping::SampleLocked, Precision::F64), None);
    let g64 = run(
        &lanes,
        &sim(Stepping::MeshLocked, Precision::F64),
        Some(gpu64()),
    );
    let g32 = run(
        &lanes,
        &sim(Stepping::MeshLocked, Precision::F32),
        Some(gpu32()),
    );
    let mut fails = vec![];
    let mut worst = [0.0f64; 3];
    let mut least_jitter = f64::INFINITY;
    for (i, l) in lanes.iter().enumerate() {
        let (m, s, a, b) = (&cpu_m[i], &cpu_s[i], &g64[i], &g32[i]);
        eprintln!(
            "{}: mesh-locked spread CPU f64 {:.2e} GPU f64 {:.2e} GPU f32 {:.2e} (periods {} {} {}); sample-locked {:.2e} (period {}); separated {}",
            label(l),
            m.diag.spread,
            a.diag.spread,
            b.diag.spread,
            m.diag.period,
            a.diag.period,
            b.diag.period,
            s.diag.spread,
            s.diag.period,
            m.m.separated_fraction
        );
        assert_eq!(
            m.m.separated_fraction,
            0.0,
            "{}: not in permanent contact",
            label(l)
        );
        assert_eq!(m.diag.sections.len(), 64, "a full ring of section points");
        worst[0] = worst[0].max(m.diag.spread);
        worst[1] = worst[1].max(a.diag.spread);
        worst[2] = worst[2].max(b.diag.spread);
        least_jitter = least_jitter.min(s.diag.spread);
        // MODEL.md §10: every cycle is stepped alike, so a periodic orbit
        // repeats to f64 rounding (1e-15 m is the bound; measured
        // <= 1e-20 m, printed); f32 to its own rounding of e (~6e-8 of a few
        // um), under the f32 floor of the period test (1e-10 m)
        let floor32 = gearlube_gpu::observe::poincare::period_floor(true, false);
        for (what, r, bound) in [
            ("CPU f64", m, 1e-15),
            ("GPU f64", a, 1e-15),
            ("GPU f32", b, floor32),
        ] {
            if r.diag.period != 1 || !(r.diag.spread <= bound) {
                fails.push(format!(
                    "{} {what}: period {}, spread {:e} (bound {bound:e})",
                    label(l),
                    r.diag.period,
                    r.diag.spread
                ));
            }
        }
        // the jitter is real: the same orbit, sample-locked, scatters its
        // section by 0.3-1.4 um (MODEL.md §10) [>= 3.4e-7 here]
        if !(s.diag.spread >= 1e-8) {
            fails.push(format!(
                "{} sample-locked: spread {:e} < 1e-8",
                label(l),
                s.diag.spread
            ));
        }
    }
    eprintln!(
        "worst mesh-locked spread: CPU f64 {:.1e}, GPU f64 {:.1e}, GPU f32 {:.1e}; least sample-locked jitter {:.1e} m",
        worst[0], worst[1], worst[2], least_jitter
    );
    assert!(fails.is_empty(), "{fails:#?}");
}

// ---------------------------------------------------------------------------
// 2. against the accurate solver
// ---------------------------------------------------------------------------

#[test]
fn mesh_locked_rk4_is_closer_to_rk45() {
    // ten periodic points: eight in permanent contact and two where the
    // teeth separate 9% of the time (1613 rpm). Not near a period-doubling:
    // at 4517 rpm (MWF) the orbit mesh-locked RK4 finds depends on its step
    // (period 3 with one substep, 2 with four, 8 with ten; RK45: period 1 to
    // its tolerance), which says nothing about the steppings' accuracy.
    let mut lanes: Vec<Lane> = contact_points().into_iter().take(8).collect();
    lanes.push(lane(Model::DNF, 1613.0));
    lanes.push(lane(Model::MWF, 1613.0));
    let s = run(&lanes, &sim(Stepping::SampleLocked, Precision::F64), None);
    let m = run(&lanes, &sim(Stepping::MeshLocked, Precision::F64), None);
    let reference: Vec<_> = lanes
        .par_iter()
        .map(|l| {
            let p: Params<f64> = Params::new(&l.phys, &l.opt);
            let sp = [Speed::new(l.speeds[0], l.phys.teeth_pinion, 1e-5, 1)];
            let mut st = Rk45::new(&p, 1e-5, DEFAULT_RTOL);
            let win = Window {
                discard: 100_000,
                average: 20_000,
            };
            run_lane(&p, &sp, win, &mut st, Start::default(), |_| {}).0[0]
        })
        .collect();
    let mut closer = 0;
    let mut worst_rdte = 0.0f64;
    let mut worst_odte = 0.0f64;
    for (i, l) in lanes.iter().enumerate() {
        let r = &reference[i];
        let ds = (s[i].m.odte / r.odte - 1.0).abs();
        let dm = (m[i].m.odte / r.odte - 1.0).abs();
        let rd = (m[i].m.rdte / r.rdte - 1.0).abs();
        worst_rdte = worst_rdte.max(rd);
        worst_odte = worst_odte.max(dm);
        closer += (dm < ds) as usize;
        eprintln!(
            "{}: ODTE off RK45 sample-locked {ds:.2e}, mesh-locked {dm:.2e}; mesh-locked RDTE {rd:.2e}; period {}",
            label(l),
            m[i].diag.period
        );
    }
    eprintln!(
        "mesh-locked closer at {closer} of {}; worst RDTE {worst_rdte:.2e}, ODTE {worst_odte:.2e}",
        lanes.len()
    );
    assert!(
        closer * 2 > lanes.len(),
        "mesh-locked closer at only {closer} of {}",
        lanes.len()
    );
    // RK4's first-order error at the jumps it still straddles (contact
    // events) and its error in between: the 2e-5
    assert!(worst_rdte <= 2e-5, "RDTE {worst_rdte:e}");
    // Since contact events are located (b80e53c) the CPU f64 scheme does
    // far better than that [RDTE 6.3e-7 (MWF 1613 rpm), ODTE 1.06e-4 (DNF
    // 6011 rpm)], and 2e-5 no longer sees a segment that spans a friction
    // reversal (tests/FAULTS.md 14: RDTE 1.9e-5, ODTE 2.0e-2 at DWF 1217
    // rpm). Three times the measured worst: a deterministic CPU run, so the
    // margin is for a change of the scheme that is meant, not for noise.
    assert!(worst_rdte <= 2e-6, "RDTE {worst_rdte:e} > 2e-6");
    assert!(worst_odte <= 3e-4, "ODTE {worst_odte:e} > 3e-4");
}

// ---------------------------------------------------------------------------
// 3. mesh-order amplitudes
// ---------------------------------------------------------------------------

/// (s = e - e_0, psi, cycles) of each sample.
type Samples = Vec<(f64, u32, u32)>;

/// A multi-sine sampled on the sample clock of 3000 rpm (40 samples a
/// cycle, 500 cycles in 20,000 samples: every order 0.5..3 has a whole
/// number of periods in the window, so the DFT sums are exact),
/// e = offset + Σ A_k cos(2π k (cycles + ψ) + φ_k): the samples and the
/// (order, amplitude) pairs.
fn multisine() -> (Samples, [(f64, f64); 4]) {
    let orders = [(0.5, 3e-7), (1.0, 2e-6), (2.0, 7e-7), (3.0, 1e-7)];
    let phases = [0.3, -1.1, 2.0, 0.7];
    let sp = Speed::<f64>::new(3000.0, 50.0, 1e-5, 1);
    let mut clock = gearlube_gpu::stepping::Clock::at(0);
    let mut out = vec![];
    let mut e0 = None;
    for _ in 0..20_000 {
        clock.advance(&sp);
        let t = clock.cycles as f64
            + (clock.psi as f64 + clock.frac as f64 / 4294967296.0) / 4294967296.0;
        let e = 4.6e-6
            + orders
                .iter()
                .zip(phases)
                .map(|(&(k, a), ph)| a * (2.0 * std::f64::consts::PI * k * t + ph).cos())
                .sum::<f64>();
        let e0 = *e0.get_or_insert(e);
        out.push((e - e0, clock.psi, clock.cycles));
    }
    (out, orders)
}

fn cpu_orders<R: Real>(samples: &[(f64, u32, u32)], m: &[u32]) -> Vec<f64> {
    use gearlube_gpu::observe::orders::{OrderAcc, orders_add, orders_finish};
    let mut acc = vec![OrderAcc::<R>::default(); m.len()];
    let mut sum = R::zero();
    for (i, &(s, psi, c)) in samples.iter().enumerate() {
        orders_add(&mut acc, m, i as u32 + 1, R::c(s), c, psi);
        sum = sum + R::c(s);
    }
    orders_finish(&acc, sum / R::c(samples.len() as f64), samples.len() as u32)
        .into_iter()
        .map(|x| x.f64())
        .collect()
}

fn gpu_orders<R: Real>(gpu: &Gpu, samples: &[(f64, u32, u32)], m: &[u32]) -> Vec<f64> {
    use gearlube_gpu::gpu::layout::OrderSample;
    let kernel = gearlube_gpu::gpu::Kernel::<R>::new(gpu).expect("kernel");
    let s: Vec<OrderSample<R>> = samples
        .iter()
        .map(|&(s, psi, cycles)| OrderSample {
            s: R::c(s),
            psi,
            cycles,
        })
        .collect();
    gearlube_gpu::gpu::orders_probe(gpu, &kernel, m, &s)
        .expect("orders probe")
        .into_iter()
        .map(|x| x.f64())
        .collect()
}

#[test]
fn order_accumulators_return_a_multisines_amplitudes() {
    let (samples, orders) = multisine();
    let m: Vec<u32> = orders.iter().map(|o| (4.0 * o.0) as u32).collect();
    // The sums are exact in exact arithmetic (whole periods), so what is
    // left is rounding: ~10x the worst measured [f64 9.4e-15, order 3 the
    // most products; f32 5.8e-7]; the issue asked for 1e-6 and 1e-4.
    let runs = [
        ("CPU f64", cpu_orders::<f64>(&samples, &m), 1e-13),
        ("CPU f32", cpu_orders::<f32>(&samples, &m), 6e-6),
        ("GPU f64", gpu_orders::<f64>(gpu64(), &samples, &m), 1e-13),
        ("GPU f32", gpu_orders::<f32>(gpu32(), &samples, &m), 6e-6),
    ];
    let mut fails = vec![];
    for (what, amps, tol) in &runs {
        let errs: Vec<f64> = amps
            .iter()
            .zip(&orders)
            .map(|(a, &(_, want))| (a / want - 1.0).abs())
            .collect();
        eprintln!(
            "{what}: relative errors {:?} (tolerance {tol:e})",
            errs.iter().map(|x| format!("{x:.1e}")).collect::<Vec<_>>()
        );
        if errs.iter().any(|e| !(e <= tol)) {
            fails.push(format!("{what}: {errs:?}"));
        }
    }
    assert!(fails.is_empty(), "{fails:#?}");
}

#[test]
fn gpu_f32_orders_agree_with_cpu_f64_on_periodic_points() {
    let lanes = contact_points();
    for stepping in [Stepping::SampleLocked, Stepping::MeshLocked] {
        let c = run(&lanes, &sim(stepping, Precision::F64), None);
        let g = run(&lanes, &sim(stepping, Precision::F32), Some(gpu32()));
        let mut worst = [0.0f64; 4];
        for (a, b) in g.iter().zip(&c) {
            for (j, (x, y)) in a.diag.amps.iter().zip(&b.diag.amps).enumerate() {
                worst[j] = worst[j].max((x / y - 1.0).abs());
            }
        }
        eprintln!(
            "{stepping:?}: GPU f32 vs CPU f64, worst relative amp_0.5, amp_1, amp_2, amp_3: {:?}",
            worst.iter().map(|x| format!("{x:.1e}")).collect::<Vec<_>>()
        );
        // Orders 1, 2, 3 carry the motion (um): f32 rounding of the state
        // and of the phasor products, ~10x the worst [mesh-locked 5.5e-7;
        // sample-locked 4.9e-6, where f32 and f64 see opposite Coulomb
        // signs at a stage on the pitch point, which mesh-locked stepping's
        // segment regimes rule out]; the issue asked for 1e-3. amp_0.5 is
        // ~1e-3 of amp_1 here (no subharmonic): noise, not compared.
        let tol = match stepping {
            Stepping::SampleLocked => 5e-5,
            Stepping::MeshLocked => 6e-6,
        };
        for (j, w) in worst.iter().enumerate().skip(1) {
            assert!(*w <= tol, "{stepping:?} order {j}: {w:e}");
        }
    }
}

// ---------------------------------------------------------------------------
// 4. the GPU against its CPU twin, and chunking
// ---------------------------------------------------------------------------

/// Lanes that meet every branch of the mesh-locked schedule: the friction
/// models' four cuts, fourier30's extra ones, separation, a sweep lane
/// whose speed change lands inside a segment, and a substep count above 1.
fn twin_lanes() -> Vec<Lane> {
    let mut v = vec![
        lane(Model::DNF, 1217.0),
        lane(Model::MWF, 4517.0),
        lane(Model::DWF, 6011.0),
        lane(Model::MNF, 1613.0),
    ];
    let mut f = lane(Model::MWF, 3011.0);
    f.opt.profile = ContactProfile::Fourier30;
    v.push(f);
    let mut sweep = lane(Model::MWF, 4217.0);
    sweep.speeds = vec![4217.0, 4391.0, 2011.0];
    v.push(sweep);
    // 2999.9 rpm: the last discarded sample (3000, t = 74.9975 cycles) lies
    // in the last step of a cycle, so the step that holds it ends on a cycle
    // start: the case where that cycle start counts as averaged
    v.push(lane(Model::DNF, 2999.9));
    v
}

fn batch_sim(stepping: Stepping) -> Simulation {
    Simulation {
        stepping,
        discard: 3000,
        average: 2000,
        substeps: Substeps::Fixed(2),
        ..Default::default()
    }
}

#[test]
fn gpu_mesh_locked_is_its_cpu_twin() {
    mesh_locked_twin(ContactEvents::Stepped);
    mesh_locked_twin(ContactEvents::Located);
}

fn mesh_locked_twin(events: ContactEvents) {
    let lanes = twin_lanes();
    let s = Simulation {
        contact_events: events,
        ..batch_sim(Stepping::MeshLocked)
    };
    let g = gpu_batch::<f32>(gpu32(), &lanes, &s, 0);
    let mut row = 0;
    let mut identical = 0;
    let mut fails = vec![];
    let mut worst = [0.0f64; 3];
    for l in &lanes {
        let pts = cpu_twin::<f32>(l, &s, 2);
        for pt in pts {
            let np = s.diag.poincare_points as usize;
            let ring = &g.sections[row * (np + 1)..row * (np + 1) + np];
            let gs = gearlube_gpu::observe::poincare::chronological(ring, g.section_counts[row]);
            let ga: Vec<f32> = g.amps[row * 4..row * 4 + 4].to_vec();
            let same = g.metrics[row] == pt.m && gs == pt.sections && ga == pt.amps;
            identical += same as usize;
            let dm = g.metrics[row]
                .reals()
                .iter()
                .zip(pt.m.reals())
                .map(|(x, y)| rel(*x as f64, y as f64, 1e-12))
                .fold(0.0, f64::max);
            let ds = gs
                .iter()
                .zip(&pt.sections)
                .map(|(x, y)| (x[0] - y[0]).abs())
                .fold(0.0, f64::max);
            // relative to 10 nm at least: an order absent from a periodic
            // orbit (amp_0.5 at 3000 rpm, period 1) is f32 rounding of its
            // sums, 4e-14 m
            let da = ga
                .iter()
                .zip(&pt.amps)
                .map(|(x, y)| rel(*x as f64, *y as f64, 1e-8))
                .fold(0.0, f64::max);
            worst = [worst[0].max(dm), worst[1].max(ds), worst[2].max(da)];
            eprintln!(
                "{} row {row}: {} (metrics {dm:.1e}, sections {ds:.1e} m, amps {da:.1e}; {} section points, GPU count {})",
                label(l),
                if same { "bit-identical" } else { "differs" },
                pt.sections.len(),
                g.section_counts[row]
            );
            // The twin's operations in the twin's order, but llvmpipe's LLVM
            // contracts some a*b + c into FMAs (as in the probe test): the
            // Hermite sampler's sums of products, which sample-locked runs
            // do not have, differ in their last bit [metrics 1.1e-7, i.e.
            // 1-2 ulp of ODTE and std; sections, step boundaries, identical;
            // amps 3.9e-6, the phasor sums of those samples]. ~10x.
            // Located, a crossing is found on the step's f32 Hermite, whose
            // last bits that contraction moves: a crossing one phase unit
            // off splits a step elsewhere, and the sections of impacting
            // orbits differ by more than their rounding [7.7e-12 m, MWF
            // 4217 rpm; metrics 3.9e-7, amps 1.2e-5]; still far below the
            // f32 period floor (1e-10 m). ~6x.
            let ds_tol = match events {
                ContactEvents::Stepped => 1e-13,
                ContactEvents::Located => 5e-11,
            };
            if !(dm <= 1e-6 && ds <= ds_tol && da <= 4e-5)
                || (g.section_counts[row] as usize).min(np) != pt.sections.len()
            {
                fails.push(format!(
                    "{} row {row}:\n  GPU {:?}\n  CPU {:?}",
                    label(l),
                    g.metrics[row],
                    pt.m
                ));
            }
            row += 1;
        }
    }
    eprintln!(
        "{}: {identical} of {row} rows bit-identical to the CPU f32 twin; worst metrics {:.1e}, sections {:.1e} m, amps {:.1e}",
        events.name(),
        worst[0],
        worst[1],
        worst[2]
    );
    assert!(fails.is_empty(), "{}", fails.join("\n"));
}

/// In f64 llvmpipe contracts nothing that changes a result (measured: every
/// row bit-identical but for the last bit of a few sums), so the f64 GPU
/// mesh-locked run is held to the CPU f64 twin far tighter than f32 can be:
/// a fraction of a phase unit lost in a Hermite weight shows here (2e-12)
/// where f32 rounds it away.
#[test]
fn gpu_f64_mesh_locked_is_the_cpu_f64_twin() {
    mesh_locked_twin_f64(ContactEvents::Stepped);
    mesh_locked_twin_f64(ContactEvents::Located);
}

/// Located, the crossings are found on the same f64 Hermites on both sides:
/// the same legs, the same bounds.
fn mesh_locked_twin_f64(events: ContactEvents) {
    let lanes = twin_lanes();
    let s = Simulation {
        precision: Precision::F64,
        contact_events: events,
        ..batch_sim(Stepping::MeshLocked)
    };
    let g = gpu_batch::<f64>(gpu64(), &lanes, &s, 0);
    let mut row = 0;
    let mut worst = [0.0f64; 3];
    for l in &lanes {
        let pts = cpu_twin::<f64>(l, &s, 2);
        for pt in pts {
            let np = s.diag.poincare_points as usize;
            let ring = &g.sections[row * (np + 1)..row * (np + 1) + np];
            let gs = gearlube_gpu::observe::poincare::chronological(ring, g.section_counts[row]);
            let dm = g.metrics[row]
                .reals()
                .iter()
                .zip(pt.m.reals())
                .map(|(x, y)| rel(*x, y, 1e-300))
                .fold(0.0, f64::max);
            let ds = gs
                .iter()
                .zip(&pt.sections)
                .map(|(x, y)| (x[0] - y[0]).abs())
                .fold(0.0, f64::max);
            let da = g.amps[row * 4..row * 4 + 4]
                .iter()
                .zip(&pt.amps)
                // relative to 1 nm at least (an absent order: 2e-23 m)
                .map(|(x, y)| rel(*x, *y, 1e-9))
                .fold(0.0, f64::max);
            worst = [worst[0].max(dm), worst[1].max(ds), worst[2].max(da)];
            assert_eq!(
                gs.len(),
                pt.sections.len(),
                "{} row {row}: section count",
                label(l)
            );
            // measured: metrics 2.4e-16, sections 0, amps 1.8e-14 (of 1 nm);
            // ~50-100x
            assert!(
                dm <= 1e-14 && ds <= 1e-19 && da <= 1e-13,
                "{} row {row}: metrics {dm:.1e}, sections {ds:.1e} m, amps {da:.1e}",
                label(l)
            );
            row += 1;
        }
    }
    eprintln!(
        "GPU f64 mesh-locked ({}) against the CPU f64 twin: metrics {:.1e}, sections {:.1e} m, amps {:.1e}",
        events.name(),
        worst[0],
        worst[1],
        worst[2]
    );
}

#[test]
fn chunking_is_invisible_for_every_column() {
    let lanes = twin_lanes();
    for stepping in [Stepping::SampleLocked, Stepping::MeshLocked] {
        let s = batch_sim(stepping);
        let runs: Vec<_> = [1u32, 7, 333, 0]
            .iter()
            .map(|&c| (c, gpu_batch::<f32>(gpu32(), &lanes, &s, c)))
            .collect();
        let (_, base) = &runs[0];
        for (c, r) in &runs[1..] {
            assert!(
                r.metrics == base.metrics,
                "{stepping:?} chunk {c}: metrics differ"
            );
            assert!(
                r.sections == base.sections && r.section_counts == base.section_counts,
                "{stepping:?} chunk {c}: sections differ"
            );
            assert!(
                r.amps == base.amps,
                "{stepping:?} chunk {c}: amplitudes differ"
            );
        }
        assert!(
            base.metrics.iter().all(|m| m.status == 1),
            "{stepping:?}: {:?}",
            base.metrics
        );
        eprintln!("{stepping:?}: chunks 1, 7, 333 and the largest give the same bits");
    }
    // past lavapipe's loop cap: 80,000 samples at 2 substeps in dispatches
    // of the largest chunk against a dispatch per sample... too slow; a
    // chunk of 333 and the largest instead, every column
    let lanes = vec![lane(Model::MWF, 4517.0), lane(Model::DWF, 1613.0)];
    for stepping in [Stepping::SampleLocked, Stepping::MeshLocked] {
        let s = Simulation {
            discard: 70_000,
            average: 10_000,
            ..batch_sim(stepping)
        };
        let a = gpu_batch::<f32>(gpu32(), &lanes, &s, 333);
        let b = gpu_batch::<f32>(gpu32(), &lanes, &s, 0);
        assert!(
            a.metrics == b.metrics && a.sections == b.sections && a.amps == b.amps,
            "{stepping:?} past the cap"
        );
        assert!(b.metrics.iter().all(|m| m.status == 1));
        eprintln!(
            "{stepping:?}: 80,000 samples (past the loop cap) alike in chunks of 333 and the largest"
        );
    }
}
