//! The steppers against each other: fixed-step RK4 (f64 and f32) against the
//! adaptive, event-landing Dormand–Prince RK45 (MODEL.md §8).

use gearlube_gpu::model::physics::CONTACT_APART;
use gearlube_gpu::model::*;
use gearlube_gpu::solver::reduce::STATUS_OK;
use gearlube_gpu::solver::rk4::Rk4;
use gearlube_gpu::solver::rk45::{self, Rk45};
use gearlube_gpu::solver::*;
use rayon::prelude::*;

const DT: f64 = 1e-5;
const WINDOW: Window = Window {
    discard: 100_000,
    average: 20_000,
};

fn params<R: Real>(model: Model, eta: f64) -> Params<R> {
    let phys = Physical {
        viscosity: eta,
        ..Default::default()
    };
    Params::new(
        &phys,
        &Options {
            model,
            ..Default::default()
        },
    )
}

fn rk4<R: Real>(p: &Params<R>, rpm: f64, substeps: u32) -> Metrics<R> {
    let sp = [Speed::<R>::new(rpm, 50.0, DT, substeps)];
    let (m, _) = run_lane(
        p,
        &sp,
        WINDOW,
        &mut Rk4::new(DT, substeps),
        Start::default(),
        |_| {},
    );
    assert_eq!(m[0].status, STATUS_OK);
    m[0]
}

/// RK45 with the speed table built for one step per sample (the phase
/// advances by one increment per sample; the solver splits it itself).
fn rk45(p: &Params<f64>, rpm: f64) -> (Metrics<f64>, Rk45) {
    let sp = [Speed::new(rpm, 50.0, DT, 1)];
    let mut st = Rk45::new(p, DT, rk45::DEFAULT_RTOL);
    let (m, _) = run_lane(p, &sp, WINDOW, &mut st, Start::default(), |_| {});
    assert_eq!(m[0].status, STATUS_OK);
    (m[0], st)
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

/// The operating points: the brief's speeds (periodic, away from commensurate
/// speeds and from the multiple-solution regime near 2000–2500 rpm) where the
/// teeth stay in contact, plus 1613 and 4217 rpm where they separate, so the
/// film and the contact events are exercised too. DNF does not read η.
fn points() -> Vec<(f64, Model, f64)> {
    let mut v = vec![];
    for &rpm in &[1217.0, 3011.0, 5981.0, 1613.0, 4217.0] {
        v.push((rpm, Model::DNF, 0.25));
        for &eta in &[0.25, 0.052] {
            v.push((rpm, Model::MWF, eta));
        }
    }
    v
}

// ---------------------------------------------------------------------------
// 7. RK4 against RK45
// ---------------------------------------------------------------------------

#[test]
fn rk4_agrees_with_rk45() {
    let res: Vec<_> = points()
        .into_par_iter()
        .map(|(rpm, model, eta)| {
            let p: Params<f64> = params(model, eta);
            let (r, _) = rk45(&p, rpm);
            let r10 = rk4(&p, rpm, 10);
            let r1 = rk4(&p, rpm, 1);
            (rpm, model, eta, r, r10, r1)
        })
        .collect();
    let mut worst = [0.0f64; 4];
    let mut fails = vec![];
    for (rpm, model, eta, r, r10, r1) in res {
        let d = [
            rel(r10.rdte, r.rdte),
            rel(r10.odte, r.odte),
            rel(r1.rdte, r.rdte),
            rel(r1.odte, r.odte),
        ];
        eprintln!(
            "{rpm:6} {} η={eta:5}: sep {:.4} | RK4x10-RK45 RDTE {:.2e} ODTE {:.2e} | RK4x1-RK45 RDTE {:.2e} ODTE {:.2e}",
            model.name(),
            r.separated_fraction,
            d[0],
            d[1],
            d[2],
            d[3]
        );
        for (w, x) in worst.iter_mut().zip(d) {
            *w = w.max(x);
        }
        // tolerances (brief, MODEL.md §8): RDTE is a mean of ~205 µm and
        // agrees to 1e-5 even though the jumps of the right-hand side make
        // RK4 first order; ODTE (sample differences of ~0.5 µm) carries that
        // first-order error: 0.07% with 10 substeps, 0.05–0.3% with one,
        // here up to 0.42% at 4217 rpm where the contact events add to it.
        if d[0] > 1e-5 || d[1] > 1e-3 || d[3] > 5e-3 {
            fails.push(format!("{rpm} {} {eta}: {d:?}", model.name()));
        }
    }
    eprintln!(
        "worst: RK4x10 RDTE {:.2e} (tol 1e-5) ODTE {:.2e} (tol 1e-3); RK4x1 RDTE {:.2e} ODTE {:.2e} (tol 5e-3)",
        worst[0], worst[1], worst[2], worst[3]
    );
    assert!(fails.is_empty(), "RK4 vs RK45 out of tolerance: {fails:#?}");
}

// ---------------------------------------------------------------------------
// 8. RK4 in f32 against f64
// ---------------------------------------------------------------------------

#[test]
fn rk4_f32_agrees_with_f64() {
    let mut cases = vec![];
    for pt in points() {
        for ns in [1, 10] {
            cases.push((pt, ns));
        }
    }
    let res: Vec<_> = cases
        .into_par_iter()
        .map(|((rpm, model, eta), ns)| {
            let p64: Params<f64> = params(model, eta);
            let p32: Params<f32> = params(model, eta);
            (rpm, model, eta, ns, rk4(&p64, rpm, ns), rk4(&p32, rpm, ns))
        })
        .collect();
    let mut worst = [0.0f64; 4];
    let mut fails = vec![];
    for (rpm, model, eta, ns, a, b) in res {
        let d = [
            rel(b.rdte as f64, a.rdte),
            rel(b.odte as f64, a.odte),
            rel(b.dte_mean as f64, a.dte_mean),
            rel(b.dte_std as f64, a.dte_std),
        ];
        eprintln!(
            "{rpm:6} {} η={eta:5} ns={ns:2}: f32-f64 RDTE {:.2e} ODTE {:.2e} mean {:.2e} std {:.2e} | sep {} vs {}",
            model.name(),
            d[0],
            d[1],
            d[2],
            d[3],
            b.separated_fraction,
            a.separated_fraction
        );
        for (w, x) in worst.iter_mut().zip(d) {
            *w = w.max(x);
        }
        // Tolerances. The physics integrates e = DTE - DTE_static (a few µm),
        // so f32 rounds e to ~6e-8 of itself (~3e-13 m); the damped dynamics
        // (decay time 1/(ζω) ≈ 0.5 ms = 50 samples) forget each rounding
        // instead of accumulating it, and the reductions sum in blocks.
        // - RDTE, mean: reported as DTE_static + mean e with DTE_static ≈
        //   205 µm in f32, i.e. to ~half an ulp = 3e-8; allow 5e-7 (8 ulp).
        //   Measured ≤ 7.5e-8.
        // - ODTE, std: statistics of the ~0.5–6 µm motion itself; the f32
        //   trajectory stays within ~1e-12 m of the f64 one, ~1e-6 of these,
        //   except where friction's sign flips: ψ in f32 resolves ~6e-8 of a
        //   cycle, so a stage landing that close to the pitch point can see
        //   the other sign of u_s than in f64, a one-stage jump of 2 μ F_en.
        //   Measured: DNF ≤ 2.2e-7, the friction models up to 7.1e-6 (1217
        //   rpm, one substep; MWF here, DWF in tests/gpu_kernel.rs); allow
        //   5e-5. (Still far tighter than the ~1e-3 one might expect: the
        //   deviation form keeps the digits that matter.)
        // - separated fraction: a sample at a crossing may fall on either
        //   side; allow 10 of 20000 samples.
        let sep = (b.separated_fraction as f64 - a.separated_fraction).abs();
        if d[0] > 5e-7 || d[2] > 5e-7 || d[1] > 5e-5 || d[3] > 5e-5 || sep > 5e-4 {
            fails.push(format!(
                "{rpm} {} {eta} ns={ns}: {d:?} sep {sep:e}",
                model.name()
            ));
        }
    }
    eprintln!(
        "worst f32-f64: RDTE {:.2e} ODTE {:.2e} mean {:.2e} std {:.2e}",
        worst[0], worst[1], worst[2], worst[3]
    );
    assert!(fails.is_empty(), "f32 vs f64 out of tolerance: {fails:#?}");
}

// ---------------------------------------------------------------------------
// 9. RK45 events, rejections, landing on samples
// ---------------------------------------------------------------------------

#[test]
fn rk45_handles_contact_events() {
    let res: Vec<_> = [(Model::DNF, 0.25), (Model::MWF, 0.25), (Model::MWF, 0.052)]
        .into_par_iter()
        .map(|(model, eta)| {
            let p: Params<f64> = params(model, eta);
            let sp = [Speed::new(1613.0, 50.0, DT, 1)];
            let mut st = Rk45::new(&p, DT, rk45::DEFAULT_RTOL);
            // observe every sample from the start, to count contact changes
            let win = Window {
                discard: 0,
                average: WINDOW.discard + WINDOW.average,
            };
            let mut last = None;
            let mut changes = 0u64;
            let mut apart = 0u64;
            run_lane(&p, &sp, win, &mut st, Start::default(), |s| {
                if last.is_some_and(|l| l != s.forces.contact) {
                    changes += 1;
                }
                last = Some(s.forces.contact);
                apart += (s.forces.contact == CONTACT_APART) as u64;
            });
            (model, eta, st.steps, st.rejected, st.events, changes, apart)
        })
        .collect();
    for (model, eta, steps, rejected, events, changes, apart) in res {
        let frac = rejected as f64 / steps as f64;
        eprintln!(
            "1613 rpm {} η={eta}: steps {steps}, rejected {rejected} ({frac:.3}), events {events}, contact changes between samples {changes}, samples apart {apart}",
            model.name()
        );
        assert!(
            apart > 0 && changes > 0,
            "the teeth must separate at 1613 rpm"
        );
        // every change of contact state seen between two samples needs at
        // least one event inside that interval; two crossings within one
        // 10 µs interval would add events without a visible change, but the
        // motion (≈ 2 crossings per 744 µs mesh cycle) has none: measured
        // events == changes. Allow 1% extra.
        assert!(
            events >= changes,
            "{events} events for {changes} contact changes"
        );
        assert!(
            events as f64 <= 1.01 * changes as f64,
            "{events} events for {changes} contact changes: spurious events"
        );
        // Rejections: measured 0.7% for DNF (about one per mesh cycle) and
        // ~5% for MWF (the film's kinks: min(ẋ, 0), saturation at h_min).
        // 10% is twice the worst; more means the step control misbehaves.
        assert!(
            frac < 0.10,
            "{} η={eta}: {rejected} of {steps} steps rejected",
            model.name()
        );
    }
}

#[test]
fn rk45_lands_on_samples() {
    // Pointwise, sample by sample, over the transient from static equilibrium
    // and into the periodic motion (3000 samples = 2.4 ms, 80 mesh cycles at
    // 1613 rpm, with separations): RK45 against RK4 with 100 substeps. Both
    // follow the same 64-bit phase (RK45 continuously, RK4 at its substeps,
    // within 2^-32 of a cycle), so the comparison sees only the steppers. A stepper that reported its state at any time but the
    // sample time would be off by ~|v|·Δt; one sample off is 1.6 µm here.
    let n = 3000;
    let win = Window {
        discard: 0,
        average: n,
    };
    for model in [Model::DNF, Model::MWF] {
        let p: Params<f64> = params(model, 0.25);
        let mut a = vec![];
        let mut st = Rk45::new(&p, DT, rk45::DEFAULT_RTOL);
        run_lane(
            &p,
            &[Speed::new(1613.0, 50.0, DT, 1)],
            win,
            &mut st,
            Start::default(),
            |s| a.push(s.e),
        );
        let mut b = vec![];
        let mut c = vec![];
        for (ns, out) in [(100, &mut b), (10, &mut c)] {
            run_lane(
                &p,
                &[Speed::new(1613.0, 50.0, DT, ns)],
                win,
                &mut Rk4::new(DT, ns),
                Start::default(),
                |s| out.push(s.e),
            );
        }
        let maxdiff = |x: &[f64], y: &[f64], shift: usize| {
            (shift..n as usize)
                .map(|i| (x[i] - y[i - shift]).abs())
                .fold(0.0, f64::max)
        };
        let d100 = maxdiff(&a, &b, 0);
        let d10 = maxdiff(&c, &b, 0);
        let shifted = maxdiff(&a, &b, 1);
        let amp = b.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        eprintln!(
            "{} 1613 rpm: max |e_RK45 - e_RK4x100| {d100:.2e} m, |e_RK4x10 - e_RK4x100| {d10:.2e}, one sample shifted {shifted:.2e}, max |e| {amp:.2e}, events {}",
            model.name(),
            st.events
        );
        assert!(st.events > 0);
        // tolerance: RK4 is first order across the jumps, so RK4x100 is itself
        // off by about (x10 - x100)/9, and an accurate RK45 sits that close to
        // it (measured ratio 0.07); 0.25 leaves room, while a solver merely as
        // good as RK4x10 would fail. And it must be far closer than a
        // one-sample shift.
        assert!(
            d100 < 0.25 * d10,
            "RK45 vs RK4x100 {d100:e}, RK4x10 vs RK4x100 {d10:e}"
        );
        assert!(
            d100 < 0.05 * shifted,
            "RK45 pointwise {d100:e} vs one-sample shift {shifted:e}"
        );
    }
}
