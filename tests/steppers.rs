//! The steppers against each other: fixed-step RK4 (f64 and f32) against the
//! adaptive, event-landing Dormand–Prince RK45 (MODEL.md §8).

// `!(x <= tol)` is how these tests say "beyond the tolerance, or NaN": a
// NaN must fail, which `x > tol` would let through.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use gearlube_gpu::model::physics::CONTACT_APART;
use gearlube_gpu::model::*;
use gearlube_gpu::observe::moments::STATUS_OK;
use gearlube_gpu::solver::rk45::{self, Rk45};
use gearlube_gpu::solver::*;
use gearlube_gpu::stepping::ContactEvents;
use gearlube_gpu::stepping::sample_locked::Rk4;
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
        &mut Rk4::new(DT, substeps, ContactEvents::Stepped),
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
        // Tolerances: RK4's own error against an accurate solver, a few
        // times the worst measured [in brackets] so that a change of the
        // stepper's accuracy shows. RDTE is a mean of ~205 um and agrees to
        // 1e-5 with 10 substeps even though the jumps of the right-hand side
        // make RK4 first order [3.3e-6, MWF 4217 rpm]; with one substep
        // [6.7e-5 at 4217 rpm, where the teeth separate a third of the time;
        // <= 2e-6 in permanent contact] 2e-4. ODTE (sample differences of
        // ~0.5 um) carries the first-order error: 1e-3 with 10 substeps
        // [3.1e-4], 5e-3 with one [3.7e-3 at 4217 rpm, where the contact
        // events add to it; MODEL.md §8: 0.05-0.3% on periodic points].
        if !(d[0] <= 1e-5 && d[1] <= 1e-3 && d[2] <= 2e-4 && d[3] <= 5e-3) {
            fails.push(format!("{rpm} {} {eta}: {d:?}", model.name()));
        }
    }
    eprintln!(
        "worst: RK4x10 RDTE {:.2e} (tol 1e-5) ODTE {:.2e} (tol 1e-3); RK4x1 RDTE {:.2e} (tol 2e-4) ODTE {:.2e} (tol 5e-3)",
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
        //   side, so a difference is a whole sample or nothing; allow one
        //   (1/20000). Measured: identical counts at every point.
        let sep = (b.separated_fraction as f64 - a.separated_fraction).abs();
        if !(d[0] <= 5e-7 && d[2] <= 5e-7 && d[1] <= 5e-5 && d[3] <= 5e-5 && sep <= 1.5 / 20000.0) {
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
                &mut Rk4::new(DT, ns, ContactEvents::Stepped),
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

// ---------------------------------------------------------------------------
// 10. what the reference points never reach: back contact, a film that
//     never lets the flanks touch, films = "both", film_in_contact
// ---------------------------------------------------------------------------

/// No load, no damping, constant stiffness (contact ratio 1: one pair, k =
/// k_m), started 50 um deep in back contact at rest: the gear rattles
/// between the flanks. In contact it is a harmonic oscillator of ω =
/// sqrt(k_m/m_e) for half a period, leaving at A ω; it crosses the backlash
/// 2b at that speed and meets the other flank likewise. So per period P =
/// 2π/ω + 4b/(Aω) each flank is touched for π/ω, the peak force is k_m A,
/// the pinion torque r_p k_m A, DTE spans ±(b + A) and, by symmetry,
/// averages to 0 with mean DTE² = [2(π/ω)(b² + A²/2) + 8bA/ω + (4b/(Aω))
/// b²/3] / P.
struct Rattle {
    phys: Physical,
    a: f64,
    omega: f64,
}

impl Rattle {
    fn new() -> Self {
        let phys = Physical {
            torque: 0.0,
            damping_ratio: 0.0,
            contact_ratio: 1.0,
            ..Physical::default()
        };
        let d = phys.derived();
        Rattle {
            omega: (phys.mesh_stiffness / d.m_e).sqrt(),
            phys,
            a: 50e-6,
        }
    }
    fn b(&self) -> f64 {
        0.5 * self.phys.backlash
    }
    fn start(&self) -> Start<f64> {
        Start {
            e: -2.0 * self.b() - self.a,
            v: 0.0,
            ..Start::default()
        }
    }
    fn period(&self) -> f64 {
        2.0 * std::f64::consts::PI / self.omega + 4.0 * self.b() / (self.a * self.omega)
    }
    /// (name, closed form) of the metrics it fixes
    fn expected(&self) -> Vec<(&'static str, f64)> {
        let (b, a, w, p) = (self.b(), self.a, self.omega, self.period());
        let pi = std::f64::consts::PI;
        let touch = (pi / w) / p;
        let flight = 4.0 * b / (a * w);
        let ms =
            (2.0 * (pi / w) * (b * b + a * a / 2.0) + 8.0 * b * a / w + flight * b * b / 3.0) / p;
        vec![
            ("back_contact_fraction", touch),
            ("separated_fraction", flight / p),
            ("rdte", ms.sqrt()),
            ("dte_std", ms.sqrt()),
            ("dte_min", -b - a),
            ("dte_max", b + a),
            ("max_fen", self.phys.mesh_stiffness * a),
            (
                "max_torque",
                self.phys.base_radius_pinion * self.phys.mesh_stiffness * a,
            ),
            ("min_film", 0.0),
            ("max_fhn", 0.0),
        ]
    }
}

#[test]
fn impact_oscillator_matches_its_closed_form() {
    let r = Rattle::new();
    let p: Params<f64> = Params::new(
        &r.phys,
        &Options {
            model: Model::DNF,
            ..Default::default()
        },
    );
    let rpm = 3011.0;
    let run = |ns: u32, rk45: bool| {
        let (m, _) = if rk45 {
            let mut st = Rk45::new(&p, DT, rk45::DEFAULT_RTOL);
            run_lane(
                &p,
                &[Speed::new(rpm, 50.0, DT, 1)],
                WINDOW,
                &mut st,
                r.start(),
                |_| {},
            )
        } else {
            run_lane(
                &p,
                &[Speed::new(rpm, 50.0, DT, ns)],
                WINDOW,
                &mut Rk4::new(DT, ns, ContactEvents::Stepped),
                r.start(),
                |_| {},
            )
        };
        assert_eq!(m[0].status, STATUS_OK);
        m[0]
    };
    eprintln!(
        "rattle: period {:.3e} s = {:.1} samples, {:.0} periods in the window",
        r.period(),
        r.period() / DT,
        WINDOW.average as f64 * DT / r.period()
    );
    let mut fails = vec![];
    for (what, m) in [("RK4 x10", run(10, false)), ("RK45", run(1, true))] {
        for (name, want) in r.expected() {
            let got = m.get(name).unwrap();
            // fractions absolute, DTE-valued and forces relative; zeros exact
            let err = match name {
                "back_contact_fraction" | "separated_fraction" => (got - want).abs(),
                "min_film" | "max_fhn" => got.abs(),
                _ => (got - want).abs() / want.abs(),
            };
            // Tolerances, ~4x the worse of the two solvers [measured]: the
            // window holds 217 periods and a part (92 samples each), and the
            // samples fall at arbitrary phases, so a fraction is off by a
            // part-period's share [RK4 1.2e-3, RK45 1.3e-4; RK4 loses the
            // most at the contact events, where its step straddles the kink
            // of the force]; RMS over the part period [4.2e-4 both]; the
            // sampled peaks miss the true one by up to 1 - cos(ω dt/2) =
            // 0.7% in one period, but over 217 a sample lands near every
            // phase [7.7e-5 force, 1.5e-5 DTE extremes]. Zeros must be exact:
            // no film here, and the flanks touch.
            let tol = match name {
                "back_contact_fraction" | "separated_fraction" => 5e-3,
                "min_film" | "max_fhn" => 0.0,
                "rdte" | "dte_std" => 2e-3,
                "dte_min" | "dte_max" => 1e-4,
                _ => 5e-4,
            };
            eprintln!(
                "  {what}: {name} {got:.6e} closed form {want:.6e}: error {err:.2e} (tol {tol:.0e})"
            );
            if !(err <= tol) {
                fails.push(format!(
                    "{what}: {name} {got:e} vs {want:e}: {err:.2e} > {tol:e}"
                ));
            }
        }
        // the mean is 0 by symmetry: compared with the motion's size, like
        // the fractions [1.4e-4]
        let mean = m.dte_mean / (r.b() + r.a);
        eprintln!("  {what}: dte_mean / (b + A) {mean:.2e}");
        if !(mean.abs() <= 1e-3) {
            fails.push(format!("{what}: mean {mean:e}"));
        }
    }
    assert!(fails.is_empty(), "{fails:#?}");
}

/// Points whose film never lets the flanks touch, films = "both",
/// film_in_contact, and friction under the film: CPU RK4 (the grid's
/// substeps) against RK45, for the metrics the reference points leave at 0
/// or never decide.
fn film_points() -> Vec<(&'static str, Physical, Options, f64)> {
    let mwf = Options {
        model: Model::MWF,
        ..Default::default()
    };
    let mnf = Options {
        model: Model::MNF,
        ..Default::default()
    };
    let both = Options {
        films: Films::Both,
        ..mwf
    };
    let fic = Options {
        film_in_contact: true,
        ..mwf
    };
    let eta = |v: f64| Physical {
        viscosity: v,
        ..Default::default()
    };
    let light = Physical {
        torque: 10.0,
        ..eta(0.25)
    };
    vec![
        ("MNF η=5.2 floating", eta(5.2), mnf, 4217.0),
        ("MWF η=5.2 floating", eta(5.2), mwf, 2011.0),
        ("MWF both T=10", light, both, 4217.0),
        ("MWF both", eta(0.25), both, 4217.0),
        ("MWF film_in_contact", eta(0.25), fic, 3011.0),
        ("MWF film_in_contact", eta(0.25), fic, 4217.0),
    ]
}

#[test]
fn film_and_flank_metrics_agree_with_rk45() {
    let res: Vec<_> = film_points()
        .into_par_iter()
        .map(|(label, phys, opt, rpm)| {
            let p: Params<f64> = Params::new(&phys, &opt);
            let a = rk4(&p, rpm, 10);
            let (b, _) = rk45(&p, rpm);
            (label, rpm, a, b)
        })
        .collect();
    // RK4 with 10 substeps (with the grid's 1-2 the peaks are off by up to
    // 8%: first order at the jumps) against RK45. Tolerances ~3x the worst
    // measured [in brackets], RK4's own error: a film or flank force that is
    // wrong moves these far outside them. (Both sides reduce through the
    // same `acc_add_sample`; a fault there is
    // `reductions_equal_a_direct_computation`'s to find.)
    let names = [
        // [6.2e-6, films=both]
        ("rdte", 2e-5),
        // [9.4e-4, 9.7e-4: film_in_contact 4217 rpm]
        ("odte", 3e-3),
        ("dte_std", 3e-3),
        // absolute [4.0e-4]
        ("separated_fraction", 1.5e-3),
        // relative, against h_min where 0 [1.7e-3, MWF η=5.2 2011 rpm]
        ("min_film", 5e-3),
        // single sampled peaks [1.6e-2, MWF η=5.2 2011 rpm]
        ("max_fhn", 5e-2),
        ("max_torque", 5e-2),
    ];
    let mut fails = vec![];
    for (label, rpm, a, b) in res {
        let mut line = format!("{label} {rpm} rpm:");
        for (name, tol) in names {
            let (x, y) = (a.get(name).unwrap(), b.get(name).unwrap());
            let e = match name {
                "separated_fraction" => (x - y).abs(),
                "min_film" => (x - y).abs() / y.abs().max(2e-6),
                _ => (x - y).abs() / y.abs().max(1e-30),
            };
            line += &format!(" {name} {e:.1e}");
            if !(e <= tol) {
                fails.push(format!("{label} {rpm}: {name} RK4 {x:e} RK45 {y:e}"));
            }
        }
        eprintln!("{line}");
    }
    assert!(fails.is_empty(), "{fails:#?}");
}

/// The streamed reductions (blocked, shifted sums; running extremes and
/// counts; the first difference reaching back into the discard) against
/// the same samples reduced directly from their definitions in README and
/// MODEL.md §8, two-pass in f64, on trajectories that touch every metric:
/// back contact (the rattle), a film that never lets the flanks touch, two
/// films, separation with friction under the film, the fourier30 profile.
#[test]
fn reductions_equal_a_direct_computation() {
    use gearlube_gpu::model::physics::{CONTACT_APART, CONTACT_BACK};
    let rattle = Rattle::new();
    let opt = |model, films, profile| Options {
        model,
        films,
        profile,
        ..Default::default()
    };
    let eta = |v: f64| Physical {
        viscosity: v,
        ..Default::default()
    };
    let light = Physical {
        torque: 10.0,
        ..eta(0.25)
    };
    let cases = vec![
        (
            "rattle",
            rattle.phys.clone(),
            opt(Model::DNF, Films::Drive, ContactProfile::Exact),
            3011.0,
            rattle.start(),
        ),
        (
            "MNF η=5.2 floating",
            eta(5.2),
            opt(Model::MNF, Films::Drive, ContactProfile::Exact),
            4217.0,
            Start::default(),
        ),
        (
            "MWF both T=10",
            light,
            opt(Model::MWF, Films::Both, ContactProfile::Exact),
            4217.0,
            Start::default(),
        ),
        (
            "MWF 4217",
            eta(0.25),
            opt(Model::MWF, Films::Drive, ContactProfile::Exact),
            4217.0,
            Start::default(),
        ),
        (
            "MWF fourier30 1613",
            eta(0.052),
            opt(Model::MWF, Films::Drive, ContactProfile::Fourier30),
            1613.0,
            Start::default(),
        ),
    ];
    let (d, n) = (20_000u32, 4_000u32);
    let mut worst = 0.0f64;
    for (label, phys, opt, rpm, start) in cases {
        let p: Params<f64> = Params::new(&phys, &opt);
        let sp = [Speed::new(rpm, 50.0, DT, 2)];
        let streamed = run_lane(
            &p,
            &sp,
            Window {
                discard: d,
                average: n,
            },
            &mut Rk4::new(DT, 2, ContactEvents::Stepped),
            start,
            |_| {},
        )
        .0[0];
        assert_eq!(streamed.status, STATUS_OK, "{label}");
        // every sample of the same trajectory: the same stepper from the same start
        let mut s: Vec<(f64, gearlube_gpu::model::Forces<f64>)> = vec![];
        run_lane(
            &p,
            &sp,
            Window {
                discard: 0,
                average: d + n,
            },
            &mut Rk4::new(DT, 2, ContactEvents::Stepped),
            start,
            |x| s.push((x.e, *x.forces)),
        );
        let dte_static = p.b + p.delta_s;
        let b = p.b;
        let win = &s[d as usize..];
        let nn = n as f64;
        let dte: Vec<f64> = win.iter().map(|x| dte_static + x.0).collect();
        let mean = dte.iter().sum::<f64>() / nn;
        let var = dte.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / nn;
        let ms = dte.iter().map(|x| x * x).sum::<f64>() / nn;
        let mut prev = s[d as usize - 1].0;
        let mut d2 = 0.0;
        for x in win {
            d2 += (x.0 - prev).powi(2);
            prev = x.0;
        }
        let both = opt.films == Films::Both;
        let film = |x: f64| {
            let drive = (b - x).max(0.0);
            if both {
                drive.min((x + b).max(0.0))
            } else {
                drive
            }
        };
        let fmax = |f: &dyn Fn(&gearlube_gpu::model::Forces<f64>) -> f64| {
            win.iter().map(|x| f(&x.1).abs()).fold(0.0, f64::max)
        };
        let direct = [
            ("rdte", ms.sqrt()),
            ("odte", (d2 / nn).sqrt()),
            ("dte_mean", mean),
            ("dte_std", var.sqrt()),
            ("dte_min", dte.iter().copied().fold(f64::INFINITY, f64::min)),
            (
                "dte_max",
                dte.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            ),
            (
                "separated_fraction",
                win.iter().filter(|x| x.1.contact == CONTACT_APART).count() as f64 / nn,
            ),
            (
                "back_contact_fraction",
                win.iter().filter(|x| x.1.contact == CONTACT_BACK).count() as f64 / nn,
            ),
            (
                "min_film",
                dte.iter().map(|&x| film(x)).fold(f64::INFINITY, f64::min),
            ),
            ("max_fen", fmax(&|f| f.f_en)),
            ("max_fhn", fmax(&|f| f.f_hn)),
            ("max_torque", fmax(&|f| f.t_mp)),
        ];
        let mut line = format!("{label}:");
        for (name, want) in direct {
            let got = streamed.get(name).unwrap();
            // relative; DTE-valued metrics and the film against the motion's
            // peak to peak, so that a sum missing its first difference or a
            // film stuck at 0 counts at the size of the motion
            let scale = match name {
                "rdte" | "dte_mean" | "dte_min" | "dte_max" | "min_film" | "dte_std" | "odte" => {
                    (streamed.dte_max - streamed.dte_min).max(1e-12)
                }
                "separated_fraction" | "back_contact_fraction" => 1.0,
                _ => want.abs().max(1.0),
            };
            let err = (got - want).abs() / scale;
            worst = worst.max(err);
            line += &format!(" {name} {err:.0e}");
            // The same f64 numbers summed in another order and about another
            // origin, or b - DTE instead of -(e + δ_s). The direct form is
            // the less accurate one: it squares DTE (~205 um), so its
            // rounding relative to the motion grows as DTE / (peak to peak),
            // largest where the film holds the flanks still [1.6e-12 mean,
            // 1.1e-12 RDTE, films=both T=10 N m, peak to peak 0.3 um; <=
            // 1e-13 elsewhere]. 1e-11; a missing first difference, a sum taken about
            // the wrong origin or a count off by one sample is >= 1e-6.
            assert!(
                err <= 1e-11,
                "{label}: {name} streamed {got:e}, direct {want:e} (error {err:.2e} of {scale:e})"
            );
        }
        eprintln!("{line}");
        // every metric is exercised somewhere (not 0 against 0 throughout)
        if label == "rattle" {
            assert!(streamed.back_contact_fraction > 0.1);
        }
        if label.contains("floating") || label.contains("both") {
            assert!(streamed.min_film > 1e-6, "{label}: {}", streamed.min_film);
        }
    }
    eprintln!("worst streamed vs direct: {worst:.1e}");
}
