//! Periodic orbits by shooting (`orbit::refine`), mesh-locked stepping,
//! contact events located.
//!
//! In permanent contact the map's determinant is known: without friction
//! the equation in contact is m_e ë + c ė + k(ψ)·(…) = F, its Jacobian's
//! trace is −c/m_e whatever the stiffness does, and by Liouville's formula
//! the N-cycle map's determinant is μ1·μ2 = exp(−c·N·T_m/m_e). The RK4 map
//! is not the flow's: per step of length h its determinant is the product
//! of the RK4 stability polynomial R(hλ) over the flow's two eigenvalues
//! λ = ω_n(−ζ ± i√(1−ζ²)), and ln R(z) = z − z⁵/120 + z⁶/144 + …, so the
//! step's determinant is off by ζ(hω_n)⁵/12 + (hω_n)⁶/72 relative (the
//! damping term first: 5.9e-9 against 6.8e-10 at h = 2.5 µs, ζ = 0.09).
//! Summed over the steps of N cycles that is the bound the test holds the
//! Liouville check to (measured at 0.8 of it), and with 8 substeps, 32x
//! smaller, it is below 1e-6.
//!
//! At impacting points the map is piecewise smooth and nothing is known in
//! closed form: the RK4 orbits are held to RK45's (in f64 at rtol 1e-10,
//! breaking its steps at ψ = 0 and at every contact event), refined by the
//! same Newton from the same seeds.

mod common;

use common::open_gpu;
use gearlube_gpu::config::{Config, Simulation, parse_str};
use gearlube_gpu::engine::{Integrated, Kernels, integrate};
use gearlube_gpu::gpu::Gpu;
use gearlube_gpu::observe::poincare;
use gearlube_gpu::orbit::{Newton, Orbit, Seed, refine, refine_with, rk45_round};
use gearlube_gpu::schedule::{Lane, grid_lanes};
use std::sync::OnceLock;

fn gpu() -> &'static Gpu {
    static G: OnceLock<Gpu> = OnceLock::new();
    G.get_or_init(|| open_gpu(true))
}

/// Permanent contact at 0.052 Pa s (the flanks never part: separated and
/// back-contact fractions 0), every model, speeds whose mesh cycle is not a
/// whole number of samples (98.6, 39.9, 24.0 and 20.1 samples). The window
/// is long enough (20,000 samples, 250 to 1,000 cycles) for the
/// two-trajectory exponent's start-up (the shadow's first offset is not
/// along the slowest direction, a bias of ln(projection)/window) to fall
/// under 1%.
fn contact_config(precision: &str, substeps: u32) -> Config {
    parse_str(
        &format!(
            "[lubricant]\nviscosity = 0.052\n\
             [simulation]\nsubsteps = {substeps}\ndiscard = 20000\naverage = 20000\n\
             stepping = \"mesh-locked\"\ncontact_events = \"located\"\nprecision = \"{precision}\"\n\
             [diagnostics]\nlyapunov = true\n\
             [grid]\nmodel = [\"DNF\", \"DWF\", \"MNF\", \"MWF\"]\nspeed_rpm = [1217.0, 3011.0, 5003.0, 5981.0]\n"
        ),
        "orbits.toml",
    )
    .expect("config")
}

/// A settled window's last section point and period as the seed, and the
/// window's two-trajectory exponent (1/s).
fn seeds(lanes: &[Lane], sim: &Simulation, g: Option<(&Gpu, &Kernels)>) -> Vec<(Seed, f64)> {
    let Integrated { tasks, .. } =
        integrate(lanes, sim, g, &|_, _| {}, &|| false).expect("integrate");
    let floor = poincare::period_floor(
        sim.precision == gearlube_gpu::config::Precision::F32 && g.is_some(),
        true,
    );
    lanes
        .iter()
        .zip(&tasks)
        .map(|(l, t)| {
            let pt = &t.points[0];
            let (period, _) = poincare::classify(&pt.sections, l.phys.derived().omega_n, floor);
            let lyap = pt.lyap.expect("an exponent") / (sim.average as f64 * sim.dt);
            let x = *pt.sections.last().expect("a section");
            (
                Seed {
                    lane: l.clone(),
                    x,
                    period,
                },
                lyap,
            )
        })
        .collect()
}

fn det(o: &Orbit) -> f64 {
    o.jacobian[0][0] * o.jacobian[1][1] - o.jacobian[0][1] * o.jacobian[1][0]
}

/// The distance of two fixed points, the rate as v/ω_n (m).
fn apart(a: [f64; 2], b: [f64; 2], omega_n: f64) -> f64 {
    (a[0] - b[0]).hypot((a[1] - b[1]) / omega_n)
}

fn mu_apart(a: &Orbit, b: &Orbit) -> f64 {
    (0..2)
        .map(|k| {
            (a.multipliers[k][0] - b.multipliers[k][0])
                .hypot(a.multipliers[k][1] - b.multipliers[k][1])
        })
        .fold(0.0, f64::max)
}

#[test]
fn permanent_contact_orbits_obey_liouville() {
    let mut cpu_f64: Vec<Orbit> = vec![];
    for (precision, on_gpu) in [("f64", false), ("f64", true), ("f32", true)] {
        let cfg = contact_config(precision, 4);
        let kernels = on_gpu.then(|| Kernels::new(gpu(), cfg.sim.precision).expect("kernels"));
        let g = kernels.as_ref().map(|k| (gpu(), k));
        let lanes = grid_lanes(&cfg).expect("lanes");
        let seeded = seeds(&lanes, &cfg.sim, g);
        let f32_run = precision == "f32";
        let newton = Newton::for_precision(f32_run);
        // from static equilibrium, far from the orbit (its fixed point is
        // some µm and 0.03 to 0.11 m/s away)
        let far: Vec<Seed> = seeded
            .iter()
            .map(|(s, _)| Seed {
                x: [0.0, 0.0],
                ..s.clone()
            })
            .collect();
        let orbits = refine(&far, &cfg.sim, g, &newton, &|| false).expect("refine");
        for (((s, lyap), o), l) in seeded.iter().zip(&orbits).zip(&lanes) {
            let d = l.phys.derived();
            let what = format!(
                "{precision} gpu {on_gpu}: {} {} rpm",
                l.opt.model.name(),
                l.speeds[0]
            );
            let cycles = o.period as f64 * o.mesh_period;
            assert_eq!(s.period, 1, "{what}: the window's period");
            assert!(o.converged && o.iterations <= 4, "{what}: {o:?}");
            assert!(o.residual <= newton.tolerance, "{what}: {o:?}");
            // the fixed point is the settled window's section point, to the
            // precision's floor
            let floor = if f32_run { 1e-10 } else { 1e-15 };
            assert!(
                apart(o.x, s.x, d.omega_n) < floor,
                "{what}: {:?} {:?}",
                o.x,
                s.x
            );
            if !l.opt.model.has_friction() {
                let want = (-d.damping / d.m_e * cycles).exp();
                let h = cfg.sim.dt / 4.0;
                let z = h * d.omega_n;
                let per_step = 0.09 * z.powi(5) / 12.0 + z.powi(6) / 72.0;
                let bound = (cycles / h).ceil() * per_step;
                let rel = (det(o) - want).abs() / want;
                // f32: the difference of f32 maps, ~1e-11 m of rounding
                // over an offset of 3e-9 m: up to 3e-3 per entry (measured
                // 5.8e-4 on the determinant)
                let tol = if f32_run { 2e-3 } else { bound };
                assert!(
                    rel <= tol,
                    "{what}: det {} against {want}: {rel:e} > {tol:e}",
                    det(o)
                );
            }
            // a stable orbit: the shadow's exponent is the slowest
            // multiplier's rate
            let fl = o.floquet_exponent();
            assert!(o.stable() && fl < 0.0, "{what}: {o:?}");
            assert!(
                (fl - lyap).abs() <= 0.01 * fl.abs(),
                "{what}: Floquet {fl}, two trajectories {lyap}"
            );
        }
        match (precision, on_gpu) {
            ("f64", false) => cpu_f64 = orbits,
            ("f64", true) => {
                for (a, b) in orbits.iter().zip(&cpu_f64) {
                    // the same map to the drivers' last bits
                    assert!(
                        apart(a.x, b.x, 1e4) < 1e-16 && mu_apart(a, b) < 1e-9,
                        "{a:?} {b:?}"
                    );
                }
            }
            _ => {
                for (a, b) in orbits.iter().zip(&cpu_f64) {
                    assert!(mu_apart(a, b) < 1e-3, "f32 multipliers: {a:?} {b:?}");
                }
            }
        }
    }
    // 8 substeps: the RK4 map's determinant within 1e-6 of Liouville's
    let cfg = contact_config("f64", 8);
    let lanes = grid_lanes(&cfg).expect("lanes");
    let seeded: Vec<Seed> = seeds(&lanes, &cfg.sim, None)
        .into_iter()
        .map(|x| x.0)
        .collect();
    let orbits = refine(
        &seeded,
        &cfg.sim,
        None,
        &Newton::for_precision(false),
        &|| false,
    )
    .expect("refine");
    for (o, l) in orbits.iter().zip(&lanes) {
        if !l.opt.model.has_friction() {
            let d = l.phys.derived();
            let want = (-d.damping / d.m_e * o.period as f64 * o.mesh_period).exp();
            let rel = (det(o) - want).abs() / want;
            assert!(
                rel < 1e-6,
                "{} {} rpm: {rel:e}",
                l.opt.model.name(),
                l.speeds[0]
            );
        }
    }
}

#[test]
fn impacting_orbits_agree_with_rk45_shooting() {
    let lanes = common::impacting();
    let sim = |precision: &str| {
        parse_str(
            &format!(
                "[simulation]\nsubsteps = 4\ndiscard = 20000\naverage = 20000\n\
                 stepping = \"mesh-locked\"\ncontact_events = \"located\"\nprecision = \"{precision}\"\n\
                 [diagnostics]\nlyapunov = true\n"
            ),
            "impacting.toml",
        )
        .expect("config")
        .sim
    };
    let (s64, s32) = (sim("f64"), sim("f32"));
    let kernels = Kernels::new(gpu(), s32.precision).expect("kernels");
    let g = Some((gpu(), &kernels));
    let cpu_seeds = seeds(&lanes, &s64, None);
    let gpu_seeds = seeds(&lanes, &s32, g);
    let plain = |v: &[(Seed, f64)]| v.iter().map(|x| x.0.clone()).collect::<Vec<_>>();
    let n64 = Newton::for_precision(false);
    let cpu = refine(&plain(&cpu_seeds), &s64, None, &n64, &|| false).expect("refine");
    let on_gpu = refine(
        &plain(&gpu_seeds),
        &s32,
        g,
        &Newton::for_precision(true),
        &|| false,
    )
    .expect("refine");
    let reference = refine_with(
        &plain(&cpu_seeds),
        &s64,
        &n64,
        &|| false,
        &mut rk45_round(1e-10),
    )
    .expect("refine");
    let mut periodic = 0;
    for (i, l) in lanes.iter().enumerate() {
        let (s, lyap) = &cpu_seeds[i];
        let what = format!(
            "{} {} rpm {} Pa s fic {}",
            l.opt.model.name(),
            l.speeds[0],
            l.phys.viscosity,
            l.opt.film_in_contact
        );
        let (a, b, r) = (&cpu[i], &on_gpu[i], &reference[i]);
        let wn = l.phys.derived().omega_n;
        eprintln!(
            "{what}: period {} | cpu it {} conv {} |F| {:.1e} mu {:?} fl {:.1} lyap {lyap:.1} | gpu32 conv {} |F| {:.1e} dx {:.1e} dmu {:.1e} | rk45 conv {} |F| {:.1e} dx {:.1e} dmu {:.1e}",
            s.period,
            a.iterations,
            a.converged,
            a.residual,
            a.multipliers,
            a.floquet_exponent(),
            b.converged,
            b.residual,
            apart(a.x, b.x, wn),
            mu_apart(a, b),
            r.converged,
            r.residual,
            apart(a.x, r.x, wn),
            mu_apart(a, r)
        );
        if s.period == 0 {
            continue;
        }
        periodic += 1;
        assert_eq!(gpu_seeds[i].0.period, s.period, "{what}: the GPU's window");
        for (o, name) in [(a, "RK4 f64"), (b, "GPU f32"), (r, "RK45")] {
            assert!(o.converged && o.iterations <= 4, "{what}: {name} {o:?}");
            assert!(o.stable(), "{what}: {name} {o:?}");
        }
        // RK4 against RK45: the RK4 map's own error at 4 substeps
        // (measured up to 2.3e-10 m and 1.4e-3; their windows' ODTE agree
        // to 4e-5 relative, tests/events.rs)
        assert!(
            apart(a.x, r.x, wn) < 1e-9,
            "{what}: fixed point against RK45"
        );
        assert!(mu_apart(a, r) < 5e-3, "{what}: multipliers against RK45");
        // the GPU's f32 map against the f64 one: ~1e-11 m of rounding over
        // a cycle (measured 7.7e-12 m) and the central difference's 1e-4
        // noise and 4e-4 truncation (measured 2.7e-3 on the multipliers)
        assert!(apart(a.x, b.x, wn) < 5e-11, "{what}: GPU f32 fixed point");
        assert!(mu_apart(a, b) < 6e-3, "{what}: GPU f32 multipliers");
        // the orbit's contraction seen two ways, on both backends
        for (o, l2) in [(a, *lyap), (b, gpu_seeds[i].1)] {
            let fl = o.floquet_exponent();
            assert!(
                (fl - l2).abs() <= 0.05 * fl.abs() + 20.0,
                "{what}: Floquet {fl}, two trajectories {l2}"
            );
        }
    }
    assert!(periodic >= 12, "{periodic} periodic impacting points");
}

#[test]
fn grid_writes_the_orbits_and_keeps_them_through_a_checkpoint() {
    use common::{bin, ok, records, write};
    let dir = tempfile::tempdir().unwrap();
    let text = "model = \"MWF\"\n[lubricant]\nviscosity = 0.25\n\
                [simulation]\ndiscard = 20000\naverage = 4000\n\
                [diagnostics]\norbits = true\nlyapunov = true\n\
                [grid]\nspeed_rpm = [1500.0, 2011.0, 2700.0, 3011.0, 4011.0, 4507.0, 5003.0]\n";
    let cfg = write(dir.path(), "orbits.toml", text);
    let names = [
        "orbit_dte",
        "orbit_rate",
        "orbit_residual",
        "newton_iterations",
        "multiplier_1_re",
        "multiplier_1_im",
        "multiplier_2_re",
        "multiplier_2_im",
        "stability",
        "floquet_exponent",
    ];
    let mut by_backend = vec![];
    for backend in ["cpu", "gpu"] {
        let out = dir.path().join(format!("{backend}.csv"));
        ok(bin()
            .arg("grid")
            .arg(&cfg)
            .arg("-o")
            .arg(&out)
            .args(["--backend", backend]));
        let (h, rows) = records(&out);
        let at = h
            .iter()
            .position(|c| c == "orbit_dte")
            .expect("orbit columns");
        assert_eq!(&h[at..at + names.len()], &names, "{backend}");
        let col =
            |r: &csv::StringRecord, n: &str| r[h.iter().position(|c| c == n).unwrap()].to_string();
        for r in &rows {
            let what = format!("{backend} {} rpm", col(r, "speed_rpm"));
            // every point here settles to period 1 (impacting from 2011 to
            // 4507 rpm), and its orbit converges from the window's point
            assert_eq!(col(r, "motion"), "period-1", "{what}");
            assert_eq!(col(r, "stability"), "stable", "{what}");
            let it: u32 = col(r, "newton_iterations").parse().unwrap();
            assert!(it <= 4, "{what}");
            let residual: f64 = col(r, "orbit_residual").parse().unwrap();
            assert!(residual <= 1e-10, "{what}: {residual}");
            let dte: f64 = col(r, "orbit_dte").parse().unwrap();
            let (lo, hi): (f64, f64) = (
                col(r, "dte_min").parse().unwrap(),
                col(r, "dte_max").parse().unwrap(),
            );
            assert!(
                dte >= lo - 1e-9 && dte <= hi + 1e-9,
                "{what}: the orbit's point lies on the window's range"
            );
            let fl: f64 = col(r, "floquet_exponent").parse().unwrap();
            let ly: f64 = col(r, "lyapunov").parse().unwrap();
            assert!(
                (fl - ly).abs() <= 0.05 * fl.abs() + 20.0,
                "{what}: {fl} {ly}"
            );
        }
        by_backend.push(
            rows.iter()
                .map(|r| col(r, "multiplier_1_re").parse::<f64>().unwrap())
                .collect::<Vec<_>>(),
        );
    }
    for (a, b) in by_backend[0].iter().zip(&by_backend[1]) {
        assert!((a - b).abs() < 6e-3, "CPU f64 against GPU f32: {a} {b}");
    }
    // the orbit's cells go through the checkpoint: a resumed run writes the
    // same file
    let big = write(
        dir.path(),
        "ck.toml",
        &text.replace(
            "speed_rpm = [1500.0, 2011.0, 2700.0, 3011.0, 4011.0, 4507.0, 5003.0]",
            "speed_rpm = { from = 1500.0, to = 5000.0, count = 24 }",
        ),
    );
    let r = common::interrupt_and_resume(dir.path(), "grid", &big, 4, "INT", |_, kept| {
        assert!((4..24).contains(&kept), "{kept}");
    });
    let full = std::fs::read(&r.full).unwrap();
    assert_eq!(full, std::fs::read(&r.part).unwrap(), "resumed CSV");

    // windows too short to settle (100 + 1000 samples): the section finds
    // no period, the period-1 orbit from the last section point converges,
    // and the row is periodic by its orbit
    let short = write(
        dir.path(),
        "short.toml",
        &text.replace(
            "discard = 20000\naverage = 4000",
            "discard = 100\naverage = 1000",
        ),
    );
    let out = dir.path().join("short.csv");
    ok(bin()
        .arg("grid")
        .arg(&short)
        .arg("-o")
        .arg(&out)
        .args(["--backend", "cpu"]));
    let (h, rows) = records(&out);
    let col =
        |r: &csv::StringRecord, n: &str| r[h.iter().position(|c| c == n).unwrap()].to_string();
    for r in &rows {
        assert_eq!(col(r, "period"), "0", "not settled");
        assert_eq!(col(r, "motion"), "period-1", "by its orbit");
        assert_eq!(col(r, "stability"), "stable");
    }

    // a sweep refines its rows too, and draws the multipliers and the
    // orbits' stability on the bifurcation diagram
    let sweep = write(
        dir.path(),
        "sweep.toml",
        "model = \"MWF\"\n[lubricant]\nviscosity = 0.25\n\
         [simulation]\ndiscard = 20000\naverage = 4000\n\
         [diagnostics]\norbits = true\n\
         [sweep]\nspeed_rpm = { from = 2000.0, to = 4500.0, ratio = 1.1 }\ndirections = [\"up\", \"down\"]\n",
    );
    let out = dir.path().join("sweep.csv");
    ok(bin()
        .arg("sweep")
        .arg(&sweep)
        .arg("-o")
        .arg(&out)
        .args(["--backend", "cpu", "--plot"]));
    let (h, rows) = records(&out);
    let st = h.iter().position(|c| c == "stability").unwrap();
    // 9 speeds each way, all on stable period-1 orbits at this viscosity
    assert!(
        rows.len() == 18 && rows.iter().all(|r| &r[st] == "stable"),
        "{} rows",
        rows.len()
    );
    for f in ["sweep_multipliers.png", "sweep_bifurcation.png"] {
        assert!(dir.path().join(f).metadata().unwrap().len() > 10_000, "{f}");
    }

    // refused where the map is not the run's own, or has no seed
    for (from, to, says) in [
        (
            "[simulation]\n",
            "[simulation]\nstepping = \"sample-locked\"\n",
            "needs [simulation] stepping = \"mesh-locked\"",
        ),
        (
            "[diagnostics]\n",
            "[diagnostics]\npoincare_points = 0\n",
            "needs the section",
        ),
    ] {
        let t = text.replace(from, to);
        let bad = write(dir.path(), "bad.toml", &t);
        let o = bin().arg("grid").arg(&bad).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(
            err.contains("[diagnostics] orbits") && err.contains(says),
            "{err}"
        );
    }
}

/// MWF at 2700 rpm, 0.25 Pa s: inside the overlap, two stable period-1
/// orbits coexist (the basin image of docs/paper.md: in contact, and
/// separated 65% of the time). Starts from both basins refine to both
/// fixed points on both backends; the orbit command, started on the
/// segment between them (0.6 of the way from the contact orbit), finds the
/// period-1 saddle between them, which no window can settle on.
#[test]
fn two_attractors_and_the_saddle_between_them() {
    use common::{bin, ok, write};
    let dir = tempfile::tempdir().unwrap();
    let text = "model = \"MWF\"\n[lubricant]\nviscosity = 0.25\n\
                [simulation]\ndiscard = 100000\naverage = 20000\n\
                [diagnostics]\norbits = true\nlyapunov = true\n\
                [starts]\ncount = 32\n\
                [grid]\nspeed_rpm = [2700.0]\n";
    let cfg = write(dir.path(), "b2700.toml", text);
    let mut found: Vec<Vec<[f64; 6]>> = vec![];
    for backend in ["cpu", "gpu"] {
        let out = dir.path().join(format!("{backend}.csv"));
        ok(bin().arg("grid").arg(&cfg).arg("-o").arg(&out).args([
            "--backend",
            backend,
            "--all-starts",
        ]));
        let (h, rows) = common::records(&out);
        let col = |r: &csv::StringRecord, n: &str| -> f64 {
            r[h.iter().position(|c| c == n).unwrap()].parse().unwrap()
        };
        // one refined orbit per attractor, each the same from every start
        let mut orbits: Vec<[f64; 6]> = vec![];
        for r in &rows {
            assert_eq!(
                &r[h.iter().position(|c| c == "stability").unwrap()],
                "stable"
            );
            let o = [
                col(r, "orbit_dte"),
                col(r, "orbit_rate"),
                col(r, "multiplier_1_re"),
                col(r, "multiplier_1_im").abs(),
                col(r, "attractor"),
                col(r, "separated_fraction"),
            ];
            match orbits.iter().find(|x| x[4] == o[4]) {
                // f32: an f32 DTE of 221 µm is written to its ulp, 2.7e-11
                // m, and the map is rounded to ~1e-11 m
                Some(x) => assert!(
                    (x[0] - o[0]).abs() < if backend == "gpu" { 6e-11 } else { 1e-12 }
                        && (x[2] - o[2]).abs() < 6e-3,
                    "{backend}: one attractor, two orbits {x:?} {o:?}"
                ),
                None => orbits.push(o),
            }
        }
        orbits.sort_by(|a, b| a[0].partial_cmp(&b[0]).unwrap());
        assert_eq!(orbits.len(), 2, "{backend}: {orbits:?}");
        // in contact, and separated
        assert!(
            orbits[0][5] == 0.0 && orbits[1][5] > 0.5,
            "{backend}: {orbits:?}"
        );
        found.push(orbits);
    }
    for (a, b) in found[0].iter().zip(&found[1]) {
        assert!(
            (a[0] - b[0]).abs() < 5e-11 && (a[1] - b[1]).abs() < 5e-11 * 2.4e4,
            "CPU and GPU fixed points: {a:?} {b:?}"
        );
        assert!(
            (a[2] - b[2]).abs() < 6e-3 && (a[3] - b[3]).abs() < 6e-3,
            "CPU and GPU multipliers: {a:?} {b:?}"
        );
    }
    // the basin image's census knows them by their orbits too
    let basins = dir.path().join("basins.csv");
    let o = bin()
        .arg("basins")
        .arg(&cfg)
        .args([
            "--speed",
            "2700",
            "--resolution",
            "8",
            "--backend",
            "cpu",
            "-o",
        ])
        .arg(&basins)
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{said}");
    assert!(said.contains("(2 attractors)"), "{said}");
    assert_eq!(
        said.matches(", μ1 ").count(),
        2,
        "both legends with their multiplier: {said}"
    );

    // the saddle: from 0.6 of the way between them
    let (p, q) = (found[0][0], found[0][1]);
    let start = format!(
        "{},{}",
        p[0] + 0.6 * (q[0] - p[0]),
        p[1] + 0.6 * (q[1] - p[1])
    );
    let point = write(
        dir.path(),
        "point.toml",
        "model = \"MWF\"\n[lubricant]\nviscosity = 0.25\n",
    );
    for backend in ["cpu", "gpu"] {
        let out = dir.path().join(format!("saddle_{backend}.csv"));
        let o = bin()
            .arg("orbit")
            .arg(&point)
            .args([
                "--speed",
                "2700",
                "--start",
                &start,
                "--backend",
                backend,
                "--plot",
                "-o",
            ])
            .arg(&out)
            .output()
            .unwrap();
        let said = String::from_utf8_lossy(&o.stdout);
        assert!(
            o.status.success(),
            "{said} {}",
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(
            said.contains("unstable: a saddle, one multiplier outside the unit circle"),
            "{backend}: {said}"
        );
        let m: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.path().join(format!("saddle_{backend}.manifest.json")))
                .unwrap(),
        )
        .unwrap();
        let orbit = &m["orbit"];
        assert_eq!(orbit["converged"], true, "{backend}");
        let mu = |k: usize| {
            let z = &orbit["multipliers"][k];
            z[0].as_f64().unwrap().hypot(z[1].as_f64().unwrap())
        };
        assert!(mu(0) > 1.0 && mu(1) < 1.0, "{backend}: {orbit}");
        let dte = orbit["dte"].as_f64().unwrap();
        // between the two attractors' fixed points, apart from both
        assert!(
            dte > p[0] + 1e-7 && dte < q[0] - 1e-7,
            "{backend}: {dte} not between {} and {}",
            p[0],
            q[0]
        );
        // its trace: one period from the fixed point
        let (h, rows) = common::records(&out);
        assert_eq!(h, ["t_s", "dte", "dte_rate"]);
        assert!(rows.len() > 40, "{}", rows.len());
        // (to an ulp: serde_json's default float parsing is not correctly
        // rounded, the CSV's is)
        let first = rows[0][1].parse::<f64>().unwrap();
        assert!(
            (first - dte).abs() <= 2.0 * f64::EPSILON * dte,
            "{backend}: {first} {dte}"
        );
        assert!(
            dir.path()
                .join(format!("saddle_{backend}_phase.png"))
                .exists()
        );
    }
}

/// The census by orbit, at reduced size of the census config (42 points of
/// its viscosity-speed range, 16 starts each, its windows): members whose
/// orbits converge stable are one attractor exactly when their refined
/// orbits coincide up to a cyclic shift. No two attractors of a point come
/// out with refined orbits within 1e-7 m of each other (100 times the
/// tolerance: the census did not split one orbit), and the GPU (f32) and
/// the CPU path count the same attractors at 95% of the points or more.
#[test]
fn the_census_knows_attractors_by_their_orbits() {
    use gearlube_gpu::engine::execute_posted;
    use gearlube_gpu::report::census::census;
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/configs/census_viscosity_speed.toml"
    ))
    .unwrap()
    .replace("count = 32", "count = 16")
    .replace(
        "speed_rpm = { from = 1500.0, to = 7000.0, ratio = 1.025 }",
        "speed_rpm = { from = 1500.0, to = 7000.0, ratio = 1.25 }",
    )
    .replace(
        "viscosity = { from = 0.02, to = 5.2, ratio = 1.0577 }",
        "viscosity = { from = 0.02, to = 5.2, ratio = 3.0 }",
    ) + "\n[diagnostics]\norbits = true\n";
    let mut cfg = parse_str(&text, "census.toml").expect("config");
    cfg.sim.keep_orbit = true;
    let lanes = grid_lanes(&cfg).expect("lanes");
    assert_eq!(lanes.len(), 42 * 16);
    let mut counts = vec![];
    for on_gpu in [false, true] {
        let out = execute_posted(
            &lanes,
            &cfg.sim,
            on_gpu.then(gpu),
            &|_, _| {},
            &|| false,
            &|_| {},
            gearlube_gpu::orbit::post_for(&cfg.sim),
        )
        .expect("run");
        let points = census(&lanes, &out.rows);
        assert_eq!(points.len(), 42);
        for p in &points {
            let inv_wn = 1.0 / lanes[p.first].phys.derived().omega_n;
            let orbit = |i: usize| -> Option<(u32, Vec<[f64; 2]>)> {
                let r = &out.rows[p.first + i][0];
                let o = r.diag.orbit?;
                let stable = o.converged && o.multipliers[0][0].hypot(o.multipliers[0][1]) < 1.0;
                stable.then(|| (r.diag.period, r.diag.sections.clone()))
            };
            // the smallest distance over cyclic shifts of two orbits
            let apart = |a: &(u32, Vec<[f64; 2]>), b: &(u32, Vec<[f64; 2]>)| -> f64 {
                let n = a.1.len();
                if a.0 != b.0 || n != b.1.len() {
                    return f64::INFINITY;
                }
                (0..n)
                    .map(|s| {
                        (0..n)
                            .map(|i| {
                                let (x, y) = (a.1[i], b.1[(i + s) % n]);
                                (x[0] - y[0]).abs().max((x[1] - y[1]).abs() * inv_wn)
                            })
                            .fold(0.0, f64::max)
                    })
                    .fold(f64::INFINITY, f64::min)
            };
            for (ga, a) in p.attractors.iter().enumerate() {
                for b in &p.attractors[ga + 1..] {
                    for &i in a {
                        for &j in b {
                            if let (Some(x), Some(y)) = (orbit(i), orbit(j)) {
                                assert!(
                                    apart(&x, &y) > 1e-7,
                                    "gpu {on_gpu}: point at lane {}: starts {i} and {j} in two attractors, orbits {:e} apart",
                                    p.first,
                                    apart(&x, &y)
                                );
                            }
                        }
                    }
                }
            }
        }
        let refined = out
            .rows
            .iter()
            .flatten()
            .filter(|r| r.diag.orbit.is_some_and(|o| o.converged))
            .count();
        let total: usize = points.iter().map(|p| p.attractors.len()).sum();
        eprintln!(
            "gpu {on_gpu}: {total} attractors, {refined} of {} rows refined",
            lanes.len()
        );
        // most of the map is periodic (measured: 71 attractors, both)
        assert!(refined * 10 >= lanes.len() * 9, "{refined} refined");
        counts.push(
            points
                .iter()
                .map(|p| p.attractors.len())
                .collect::<Vec<_>>(),
        );
    }
    let same = counts[0]
        .iter()
        .zip(&counts[1])
        .filter(|(a, b)| a == b)
        .count();
    assert!(
        same * 100 >= 95 * counts[0].len(),
        "attractor counts agree at {same} of {} points: CPU {:?}, GPU {:?}",
        counts[0].len(),
        counts[0],
        counts[1]
    );
}

/// `check` with `[diagnostics] orbits`: the GPU's refined orbits against
/// RK45's own shooting from their fixed points, within `check::ORBIT_X`
/// and `ORBIT_MU`; a GPU run with a skewed parameter fails on them. (1500
/// rpm is a whole 80 samples per mesh cycle: RK45's section used to miss
/// every cycle start there, and its shooting could not start.)
#[test]
fn check_holds_the_orbits_to_rk45_shooting() {
    use common::{bin, write};
    let dir = tempfile::tempdir().unwrap();
    let cfg = write(
        dir.path(),
        "check.toml",
        "model = \"MWF\"\n[lubricant]\nviscosity = 0.25\n\
         [simulation]\ndiscard = 20000\naverage = 4000\n\
         [diagnostics]\norbits = true\n\
         [grid]\nspeed_rpm = [1500.0, 2011.0, 2700.0, 3011.0, 4011.0, 4507.0, 5003.0]\n",
    );
    let o = bin()
        .arg("check")
        .arg(&cfg)
        .args(["--samples", "7"])
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{said}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(said.contains("orbits: 7 of 7 refined on the GPU"), "{said}");
    assert!(said.contains("all within tolerance"), "{said}");
    let o = bin()
        .arg("check")
        .arg(&cfg)
        .args(["--samples", "7"])
        .env("GEARLUBE_CHECK_SKEW", "mesh_stiffness:1.01")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "a skewed GPU run passed");
    assert!(err.contains("orbit |dx|"), "{err}");
}

/// The census's settle round and the orbit's own period: at 2700 rpm with
/// a window too short to settle (100 + 1000 samples; a grid row there has
/// no period, see above), the members that found none get a second window
/// from where they ended, and the contact members' sections repeat in it;
/// an orbit refined as period 3 from a still-settling f32 section whose
/// points repeat every cycle is refined again as period 1. Every member is
/// then one of the two period-1 attractors, on both backends.
#[test]
fn the_census_settles_members_and_finds_their_own_period() {
    use common::{bin, ok, records, write};
    let dir = tempfile::tempdir().unwrap();
    let cfg = write(
        dir.path(),
        "settle.toml",
        "model = \"MWF\"\n[lubricant]\nviscosity = 0.25\n\
         [simulation]\ndiscard = 100\naverage = 1000\n\
         [diagnostics]\norbits = true\n\
         [starts]\ncount = 16\n\
         [grid]\nspeed_rpm = [2700.0]\n",
    );
    for backend in ["cpu", "gpu"] {
        let out = dir.path().join(format!("{backend}.csv"));
        ok(bin().arg("grid").arg(&cfg).arg("-o").arg(&out).args([
            "--backend",
            backend,
            "--all-starts",
        ]));
        let (h, rows) = records(&out);
        let col =
            |r: &csv::StringRecord, n: &str| r[h.iter().position(|c| c == n).unwrap()].to_string();
        let mut attractors = std::collections::BTreeSet::new();
        for r in &rows {
            assert_eq!(col(r, "motion"), "period-1", "{backend}: {r:?}");
            assert_eq!(col(r, "stability"), "stable", "{backend}");
            attractors.insert(col(r, "attractor"));
            if col(r, "separated_fraction") == "0e0" {
                // settled in the second window
                assert_eq!(col(r, "period"), "1", "{backend}: a contact member");
            }
        }
        assert_eq!(attractors.len(), 2, "{backend}");
    }
}

// ---------------------------------------------------------------------------
// the bounds of a refined orbit (issue 28 B)
// ---------------------------------------------------------------------------

/// A refined orbit with the given points (the last is x), residual and
/// leading multipliers.
fn made(points: Vec<[f64; 2]>, residual: f64, mu: [f64; 2]) -> Orbit {
    Orbit {
        x: *points.last().expect("a point"),
        residual,
        iterations: 3,
        converged: true,
        multipliers: [[mu[0], 0.0], [mu[1], 0.0]],
        jacobian: [[0.0; 2]; 2],
        period: points.len() as u32,
        mesh_period: 60.0 / (50.0 * 1620.0),
        points,
    }
}

/// DNF fourier30 0.25 Pa s, 4 substeps, the period-2 orbit 3.5 rpm below
/// its doubling (1620 rpm): its two points 1.2 µm apart, the unstable
/// period-1 orbit between them. Refined in f32 with |μ1| 1.029 (its error
/// bound then 4 r / (1 − |μ1|) = 4e-4 m), or with μ1 = 0.9999 just past
/// the doubling, the old re-refinement read its points as period 1 and put
/// the period-1 orbit in its place. Now the bound is r / min|1 − μ_i|
/// capped at 1e-3 of the orbit's magnitude: its own period is 2, and the
/// period-1 orbit between its points does not coincide with it; a period-1
/// orbit seen over two cycles still comes out period 1.
#[test]
fn a_period_two_orbit_is_not_taken_for_the_period_one_orbit_between_its_points() {
    let wn = gearlube_gpu::model::Physical::default().derived().omega_n;
    let a = [3.2589e-5, 0.41072];
    let b = [3.3829e-5, 0.39514];
    let mid = [3.3209e-5, 0.40293];
    for mu1 in [1.029, 0.9999, 0.953] {
        let two = made(vec![b, a], 1e-10, [mu1, 0.3]);
        assert!(
            gearlube_gpu::orbit::error_bound(two.residual, two.multipliers, 3.4e-5) <= 3.4e-8,
            "the bound is capped"
        );
        assert_eq!(
            gearlube_gpu::orbit::own_period(&two, wn),
            2,
            "|μ1| {mu1}: a period-2 orbit's own period"
        );
        let one = made(vec![mid], 1e-12, [-1.0145, 0.29]);
        assert!(
            !gearlube_gpu::orbit::coincide(&two, &one, wn),
            "|μ1| {mu1}: the period-1 orbit between the points taken for the period-2 orbit"
        );
    }
    // a period-1 orbit over two cycles: its own period is 1, and its
    // period-1 refinement is it
    let twice = made(vec![a, [a[0] + 2e-11, a[1]]], 1e-10, [0.5, 0.1]);
    assert_eq!(gearlube_gpu::orbit::own_period(&twice, wn), 1);
    let once = made(vec![[a[0] + 1e-11, a[1]]], 1e-11, [0.25, 0.01]);
    assert!(gearlube_gpu::orbit::coincide(&twice, &once, wn));
}

/// `Orbit::stable` said "stable" for a Newton that did not converge (the
/// `orbit` command printed it); an orbit is stable only where it is one.
#[test]
fn an_orbit_that_did_not_converge_is_not_stable() {
    let mut o = made(vec![[1e-6, 0.01]], 1e-3, [0.5, 0.1]);
    assert!(o.stable());
    o.converged = false;
    assert!(!o.stable(), "unconverged, yet stable");
}

/// The f32 maps' Newton at a 33–35 µm orbit (DNF fourier30 0.25 Pa s, 4
/// substeps, the period-2 orbit at 1600 and 1560 rpm): with the absolute
/// tolerance and offset (1e-10 and 3e-9 m, sized for few-µm orbits) the
/// GPU's |μ1| was 0.602 and 0.533 where CPU f64 (and an independent
/// shooting code) give 0.536; scaled by the orbit's magnitude in f32 ulps,
/// and divided by the offsets as applied, 0.536 at both. Held to 0.01: the
/// f32 map's rounding over the Jacobian's offsets (its ~1e-10 m at 2.4e-8
/// m offsets, amplified by the map's stretching) is a few 1e-3.
#[test]
fn f32_multipliers_of_a_large_orbit_match_f64() {
    let cfg = parse_str(
        "model = \"DNF\"\n[simulation]\nsubsteps = 4\ncontact_profile = \"fourier30\"\n\
         stepping = \"mesh-locked\"\ncontact_events = \"located\"\nprecision = \"f32\"\n",
        "large.toml",
    )
    .expect("config");
    let kernels = Kernels::new(gpu(), cfg.sim.precision).expect("kernels");
    let ds = cfg.phys.derived().dte_static;
    for rpm in [1600.0, 1560.0] {
        let seed = Seed {
            lane: Lane {
                phys: cfg.phys.clone(),
                opt: cfg.opt,
                speeds: vec![rpm],
                ..Lane::default()
            },
            x: [2.37195e-4 - ds, 0.411],
            period: 2,
        };
        let sim64 = Simulation {
            precision: gearlube_gpu::config::Precision::F64,
            ..cfg.sim.clone()
        };
        let cpu = refine(
            std::slice::from_ref(&seed),
            &sim64,
            None,
            &Newton::for_precision(false),
            &|| false,
        )
        .expect("cpu")
        .remove(0);
        let g = refine(
            &[Seed { x: cpu.x, ..seed }],
            &cfg.sim,
            Some((gpu(), &kernels)),
            &Newton::for_precision(true),
            &|| false,
        )
        .expect("gpu")
        .remove(0);
        let m = |o: &Orbit| o.multipliers[0][0].hypot(o.multipliers[0][1]);
        eprintln!(
            "{rpm} rpm: |μ1| CPU f64 {:.4}, GPU f32 {:.4}",
            m(&cpu),
            m(&g)
        );
        assert!(cpu.converged && g.converged, "{rpm}: {cpu:?} {g:?}");
        assert!(
            (m(&cpu) - m(&g)).abs() <= 0.01,
            "{rpm} rpm: |μ1| CPU f64 {}, GPU f32 {}",
            m(&cpu),
            m(&g)
        );
    }
}
