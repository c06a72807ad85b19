//! `trace`: periodicity of a periodic point, RMS against `grid`/`sweep`
//! RDTE (same stepper), force columns against the model's functions, the
//! CLI's outputs and errors, and the paper's 2500 rpm down branch.

// `!(x <= tol)` is how these tests say "beyond the tolerance, or NaN": a
// NaN must fail, which `x > tol` would let through.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use gearlube_gpu::config::{Config, parse_str};
use gearlube_gpu::engine::run_cpu;
use gearlube_gpu::model::physics::{CONTACT_APART, forces};
use gearlube_gpu::model::{Model, Params};
use gearlube_gpu::schedule::Lane;
use gearlube_gpu::schedule::substeps::{bound, choose};
use gearlube_gpu::trace::{self, Branch, Trace};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_gearlube-gpu"))
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn run_ok(c: &mut Command) {
    let o = c.output().unwrap();
    assert!(
        o.status.success(),
        "{:?} failed ({:?}): {}",
        c,
        o.status,
        String::from_utf8_lossy(&o.stderr)
    );
}

/// The paper's reference case (all defaults), its discard/average, 3000 rpm
/// where a mesh period is 40 samples exactly.
const POINT: &str = r#"
[simulation]
discard = 100000
average = 20000
[grid]
speed_rpm = [3000.0, 2011.0]
model = ["DNF", "DWF", "MNF", "MWF"]
"#;

/// A short sweep through the superharmonic region: the down branch reaches
/// 2400 rpm separated (upper branch), which exercises film and friction.
const SWEEP: &str = r#"
[simulation]
discard = 20000
average = 4000
[sweep]
speed_rpm = { from = 2400.0, to = 2800.0, ratio = 1.04 }
model = ["DNF", "DWF", "MNF", "MWF"]
"#;

fn cfg(text: &str) -> Config {
    parse_str(text, "test.toml").unwrap()
}

fn traces(c: &Config, rpm: f64, branch: Option<Branch>, cycles: u32) -> Vec<Trace> {
    let plan = trace::plan(c, rpm, branch, cycles).unwrap();
    trace::compute(c, &plan, &|_, _| {}, &|| false).unwrap()
}

#[test]
fn samples_per_cycle_are_whole_at_3000_rpm() {
    assert_eq!(trace::samples_for(1, 3000.0, 50.0, 1e-5), 40);
    assert_eq!(trace::samples_for(500, 3000.0, 50.0, 1e-5), 20000);
    // 2500 rpm: 48 per cycle; 2011 rpm: 59.67 per cycle, rounded up
    assert_eq!(trace::samples_for(20, 2500.0, 50.0, 1e-5), 960);
    assert_eq!(trace::samples_for(3, 2011.0, 50.0, 1e-5), 180);
}

#[test]
fn periodic_point_repeats_with_the_mesh_period() {
    let c = cfg(POINT);
    let tr = traces(&c, 3000.0, None, 50);
    assert_eq!(tr.len(), 4);
    let period = 40;
    for t in &tr {
        assert_eq!(t.rows.len(), 50 * period);
        let dte_scale = t.rows.iter().map(|r| r.dte.abs()).fold(0.0, f64::max);
        let amp = t.rows.iter().map(|r| r.e).fold(f64::NEG_INFINITY, f64::max)
            - t.rows.iter().map(|r| r.e).fold(f64::INFINITY, f64::min);
        let tmp_scale = t
            .rows
            .iter()
            .map(|r| r.forces.t_mp.abs())
            .fold(0.0, f64::max);
        let mut worst_dte: f64 = 0.0;
        let mut worst_tmp: f64 = 0.0;
        for j in 0..t.rows.len() - period {
            let (a, b) = (&t.rows[j], &t.rows[j + period]);
            worst_dte = worst_dte.max((b.dte - a.dte).abs());
            worst_tmp = worst_tmp.max((b.forces.t_mp - a.forces.t_mp).abs());
            assert_eq!(a.forces.contact, b.forces.contact);
            assert_eq!(a.forces.pairs, b.forces.pairs);
        }
        eprintln!(
            "{}: max |DTE(t+T) - DTE(t)| = {:.3e} m = {:.3e} of max DTE, {:.3e} of the peak-to-peak {:.3e} m; T_mp {:.3e} relative",
            t.model.name(),
            worst_dte,
            worst_dte / dte_scale,
            worst_dte / amp,
            amp,
            worst_tmp / tmp_scale
        );
        // At 3000 rpm a cycle is 40 samples exactly, so the phase at every
        // stage repeats bit for bit and what is left after the discard is
        // the transient (decays like exp(-ζ ω_n t), e^-2000 after 1 s:
        // nothing) and rounding. Bounded on the peak-to-peak swing of DTE (a
        // few um), not on its 200 um offset [<= 4.6e-15 of the swing, T_mp
        // 6.2e-16 of its peak]
        assert!(
            worst_dte <= 5e-14 * amp,
            "{}: {worst_dte:e} vs swing {amp:e}",
            t.model.name()
        );
        assert!(
            worst_tmp <= 1e-14 * tmp_scale,
            "{}: T_mp {worst_tmp:e}",
            t.model.name()
        );
    }
}

fn read_csv(path: &Path) -> (csv::StringRecord, Vec<csv::StringRecord>) {
    let mut r = csv::Reader::from_path(path).unwrap();
    let h = r.headers().unwrap().clone();
    (h, r.records().map(|x| x.unwrap()).collect())
}

fn col(h: &csv::StringRecord, name: &str) -> usize {
    h.iter()
        .position(|c| c == name)
        .unwrap_or_else(|| panic!("no column {name}"))
}

/// RMS of the `dte` column over the first `n` rows of each model.
fn rms_by_model(path: &Path, n: usize) -> BTreeMap<String, f64> {
    let (h, rows) = read_csv(path);
    let (im, id) = (col(&h, "model"), col(&h, "dte"));
    let mut by: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    for r in &rows {
        by.entry(r[im].to_string())
            .or_default()
            .push(r[id].parse().unwrap());
    }
    by.into_iter()
        .map(|(m, v)| {
            assert!(v.len() >= n, "{m}: {} rows < {n}", v.len());
            let s: f64 = v[..n].iter().map(|x| x * x).sum();
            (m, (s / n as f64).sqrt())
        })
        .collect()
}

#[test]
fn rms_over_the_averaging_window_is_the_grid_rdte() {
    let d = tempfile::tempdir().unwrap();
    let cfgp = write(d.path(), "point.toml", POINT);
    let grid = d.path().join("grid.csv");
    run_ok(
        bin()
            .arg("grid")
            .arg(&cfgp)
            .arg("-o")
            .arg(&grid)
            .args(["--backend", "cpu"]),
    );
    let (h, rows) = read_csv(&grid);
    let (im, is, ir) = (col(&h, "model"), col(&h, "speed_rpm"), col(&h, "rdte"));
    let mut checked = 0;
    // 3000 rpm: periodic, in contact; 2011 rpm: 59.67 samples per cycle, so
    // the recorded window is not a whole number of cycles; 336 cycles cover
    // the 20000-sample averaging window in both cases
    for (rpm, cycles) in [(3000.0, 500u32), (2011.0, 336)] {
        let out = d.path().join(format!("trace_{rpm}.csv"));
        run_ok(
            bin()
                .arg("trace")
                .arg(&cfgp)
                .args(["--speed", &rpm.to_string(), "--cycles", &cycles.to_string()])
                .arg("-o")
                .arg(&out),
        );
        let rms = rms_by_model(&out, 20000);
        for r in rows.iter().filter(|r| r[is].parse::<f64>().unwrap() == rpm) {
            let rdte: f64 = r[ir].parse().unwrap();
            let got = rms[&r[im]];
            let rel = (got - rdte).abs() / rdte;
            eprintln!(
                "{} {rpm} rpm: trace RMS {got:e}, grid RDTE {rdte:e}, rel {rel:.2e}",
                &r[im]
            );
            // Same stepper, same samples: only the summation differs (the
            // grid sums e = DTE - DTE_static about the state at the end of
            // the discard in blocks of 256 and forms sqrt(mean² + var); here
            // DTE² is summed directly) [<= 1.5e-14]
            assert!(rel <= 1.5e-13, "{} {rpm}: {rel:e}", &r[im]);
            checked += 1;
        }
    }
    assert_eq!(checked, 8);
}

#[test]
fn down_branch_is_the_sweep_lane() {
    let c = cfg(SWEEP);
    let sw = c.sweep.as_ref().unwrap();
    let lowest = sw.speeds[0];
    let tr = traces(&c, lowest, Some(Branch::Down), 200);
    // the sweep lanes at the same speeds, on the CPU path of `sweep`
    let mut down = sw.speeds.clone();
    down.reverse();
    let lanes: Vec<Lane> = tr
        .iter()
        .map(|t| {
            let mut opt = c.opt;
            opt.model = t.model;
            Lane {
                phys: c.phys.clone(),
                opt,
                speeds: down.clone(),
                direction: None,
                ..Default::default()
            }
        })
        .collect();
    let subs: Vec<u32> = lanes
        .iter()
        .map(|l| choose(&bound(&l.phys, &l.opt, c.sim.dt), c.sim.substeps).0)
        .collect();
    let ms = run_cpu(&lanes, &subs, &c.sim, &|_, _| {}).unwrap();
    for (t, m) in tr.iter().zip(&ms) {
        assert_eq!(t.path.len(), down.len() - 1);
        assert!(t.rows.len() >= c.sim.average as usize);
        let n = c.sim.average as usize;
        let rms = (t.rows[..n].iter().map(|r| r.dte * r.dte).sum::<f64>() / n as f64).sqrt();
        let rdte = m.last().unwrap().m.rdte;
        let rel = (rms - rdte).abs() / rdte;
        eprintln!(
            "{} down to {lowest} rpm: RMS {rms:e} sweep RDTE {rdte:e} rel {rel:.2e}",
            t.model.name()
        );
        // the same trajectory as the sweep's down lane: summation order only
        // [<= 6.1e-15]
        assert!(rel <= 6e-14, "{}: {rel:e}", t.model.name());
    }
    // the upper branch separates here: the film/friction columns are exercised
    assert!(
        tr.iter()
            .all(|t| t.rows.iter().any(|r| r.forces.contact == CONTACT_APART))
    );
}

#[test]
fn force_columns_match_the_model_at_the_recorded_states() {
    let d = tempfile::tempdir().unwrap();
    let cfgp = write(d.path(), "sweep.toml", SWEEP);
    let out = d.path().join("t.csv");
    run_ok(
        bin()
            .arg("trace")
            .arg(&cfgp)
            .args(["--speed", "2400", "--branch", "down", "--cycles", "30"])
            .arg("-o")
            .arg(&out),
    );
    let c = cfg(SWEEP);
    let (h, rows) = read_csv(&out);
    let i = |n: &str| col(&h, n);
    assert_eq!(h.iter().collect::<Vec<_>>(), trace::COLUMNS.to_vec());
    let dte_static = c.phys.derived().dte_static;
    let b = c.phys.derived().b;
    let omega = std::f64::consts::PI * 2400.0 / 30.0;
    let mut params: BTreeMap<String, Params<f64>> = BTreeMap::new();
    for m in Model::ALL {
        let mut opt = c.opt;
        opt.model = m;
        params.insert(m.name().into(), Params::new(&c.phys, &opt));
    }
    let cols = ["f_en", "f_hn_squeeze", "f_hn_entrain", "f_friction", "t_mp"];
    // per model and column: largest |value| (the scale) and largest error
    let mut err: BTreeMap<(String, &str), (f64, f64)> = BTreeMap::new();
    let mut states: BTreeMap<String, [usize; 3]> = BTreeMap::new();
    let mut prev_t: BTreeMap<String, f64> = BTreeMap::new();
    for r in &rows {
        let model = r[i("model")].to_string();
        let p = &params[&model];
        let num = |n: &str| r[i(n)].parse::<f64>().unwrap();
        // psi is a u32 fraction of 2^32 written exactly (shortest round trip)
        let psi = num("psi");
        let psi_u = (psi * 4294967296.0).round();
        assert_eq!(psi_u * (1.0 / 4294967296.0), psi);
        let (dte, v) = (num("dte"), num("dte_rate"));
        // e from the written DTE: loses at most an ulp of 2e-4 m (3e-20 m),
        // k·Δe ~ 1e-11 N, far below the tolerance below
        let f = forces(p, psi_u as u32, omega, dte - dte_static, v);
        assert_eq!(
            r[i("contact")],
            *trace::contact_name(f.contact),
            "{model} at t = {}",
            &r[i("t")]
        );
        assert_eq!(r[i("pairs")].parse::<u32>().unwrap(), f.pairs);
        assert!((num("film") - (b - dte)).abs() <= 1e-18, "film is b - DTE");
        let t = num("t");
        if let Some(t0) = prev_t.insert(model.clone(), t) {
            assert!(((t - t0) - c.sim.dt).abs() < 1e-12, "one row per sample");
        }
        states.entry(model.clone()).or_default()[f.contact as usize] += 1;
        for (name, want) in
            cols.iter()
                .zip([f.f_en, f.f_hn_squeeze, f.f_hn_entrain, f.f_friction, f.t_mp])
        {
            let e = err.entry((model.clone(), name)).or_insert((0.0, 0.0));
            e.0 = e.0.max(want.abs());
            e.1 = e.1.max((num(name) - want).abs());
        }
    }
    assert_eq!(states.len(), 4);
    for ((m, name), (scale, e)) in &err {
        eprintln!("{m} {name}: scale {scale:.3e}, max error {e:.3e}");
        // rounding of the written state only (see above) [<= 1.5e-15 of
        // the column's scale, F_en 7.3e-12 N of 5.6e3]: 2e-14
        assert!(
            *e <= 2e-14 * scale.max(1e-30),
            "{m} {name}: {e:e} of {scale:e}"
        );
    }
    // the film models have film force, the others none; friction only with F
    for m in ["MNF", "MWF"] {
        assert!(err[&(m.to_string(), "f_hn_squeeze")].0 > 0.0);
    }
    for m in ["DNF", "DWF"] {
        assert_eq!(err[&(m.to_string(), "f_hn_squeeze")].0, 0.0);
        assert_eq!(err[&(m.to_string(), "f_hn_entrain")].0, 0.0);
    }
    assert_eq!(err[&("DNF".to_string(), "f_friction")].0, 0.0);
    assert!(err[&("DWF".to_string(), "f_friction")].0 > 0.0);
    // both drive contact and separation were recorded for every model
    for (m, s) in &states {
        assert!(s[0] > 0 && s[1] > 0, "{m}: {s:?}");
    }
}

#[test]
fn cli_errors_and_overwrite() {
    let d = tempfile::tempdir().unwrap();
    let nosweep = write(d.path(), "point.toml", POINT);
    let out = d.path().join("t.csv");
    // --branch without [sweep]: a config error naming the table
    let o = bin()
        .arg("trace")
        .arg(&nosweep)
        .args(["--speed", "2500", "--branch", "up"])
        .arg("-o")
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("[sweep]"));
    for bad in ["-5", "0", "NaN", "200000"] {
        let o = bin()
            .arg("trace")
            .arg(&nosweep)
            .args(["--speed", bad])
            .arg("-o")
            .arg(&out)
            .output()
            .unwrap();
        assert_eq!(
            o.status.code(),
            Some(2),
            "--speed {bad}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
    let o = bin()
        .arg("trace")
        .arg(&nosweep)
        .args(["--speed", "3000", "--cycles", "0"])
        .arg("-o")
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(!out.exists());
    // a config without a model axis traces its one model
    let one = write(
        d.path(),
        "one.toml",
        "model = \"DWF\"\n[simulation]\ndiscard = 1000\naverage = 100\n",
    );
    run_ok(
        bin()
            .arg("trace")
            .arg(&one)
            .args(["--speed", "3000", "--cycles", "2"])
            .arg("-o")
            .arg(&out),
    );
    let (_, rows) = read_csv(&out);
    assert_eq!(rows.len(), 80);
    assert!(rows.iter().all(|r| &r[0] == "DWF"));
    assert!(
        trace::outputs(&out, false)[0].exists(),
        "manifest beside the CSV"
    );
    // refuses to overwrite without --force: a refused command line, exit 2
    let o = bin()
        .arg("trace")
        .arg(&one)
        .args(["--speed", "3000"])
        .arg("-o")
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--force"));
    run_ok(
        bin()
            .arg("trace")
            .arg(&one)
            .args(["--speed", "3000", "--force"])
            .arg("-o")
            .arg(&out),
    );
    assert_eq!(read_csv(&out).1.len(), 20 * 40);
}

/// The acceptance command: the paper's config, down branch to 2500 rpm, the
/// four plots. The point is on the upper branch (Fig. 14): the flanks
/// separate for a large part of each cycle in every model.
#[test]
fn paper_2500_down_branch_plots() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("trace.csv");
    let paper = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/paper.toml");
    run_ok(
        bin()
            .arg("trace")
            .arg(&paper)
            .args(["--speed", "2500", "--branch", "down", "--plot"])
            .arg("-o")
            .arg(&out),
    );
    let files = trace::outputs(&out, true);
    assert_eq!(files.len(), 5, "manifest and four plots");
    for f in &files {
        let len = std::fs::metadata(f)
            .unwrap_or_else(|_| panic!("{} missing", f.display()))
            .len();
        if f.extension().is_some_and(|e| e == "png") {
            // a drawn 1200x720 plot is tens of kB; an empty canvas a few
            assert!(len > 20_000, "{} is {len} bytes", f.display());
        }
    }
    let man: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.with_file_name("trace.manifest.json")).unwrap(),
    )
    .unwrap();
    let models = man["trace"]["models"].as_array().unwrap();
    assert_eq!(models.len(), 4);
    for m in models {
        let sep = m["recorded_window"]["separated_fraction"].as_f64().unwrap();
        let lo = m["recorded_window"]["dte_min"].as_f64().unwrap();
        // upper branch: separated most of the time, DTE far below b = 200 µm
        assert!(
            sep > 0.3 && lo < 190e-6,
            "{}: separated {sep}, DTE min {lo}",
            m["model"]
        );
    }
}
