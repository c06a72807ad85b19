//! The paths a user takes that the other suites do not: `sweep` through
//! the CLI (rows, direction, the jumps file, shards, interrupt and resume),
//! `trace --branch up`, `check` failing, `devices`, the guard that turns an
//! unfinished instance into an error, and the exit statuses of the README
//! (0 success, 1 a failed run or check, 2 an invalid config or command line,
//! 130 interrupted).

mod common;
use common::*;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn run(c: &mut Command) -> Output {
    c.output().unwrap()
}

fn ok(c: &mut Command) -> Output {
    let o = run(c);
    assert!(
        o.status.success(),
        "{c:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).to_string()
}

/// Three viscosities of MWF over 2000-3200 rpm, both directions: six lanes,
/// short windows (what they move is where a jump falls, which is not
/// pinned here).
const SWEEP: &str = r#"
model = "MWF"
[simulation]
discard = 4000
average = 1000
[sweep]
speed_rpm = { from = 2000.0, to = 3200.0, ratio = 1.05 }
viscosity = [0.05, 0.25, 1.0]
"#;

#[test]
fn sweep_writes_rows_jumps_and_shards_through_the_cli() {
    let d = tempfile::tempdir().unwrap();
    let cfg = write(d.path(), "s.toml", SWEEP);
    let out = d.path().join("s.csv");
    ok(bin()
        .args(["sweep"])
        .arg(&cfg)
        .arg("-o")
        .arg(&out)
        .args(["--backend", "gpu"]));
    let (h, rows) = records(&out);
    let speeds: Vec<f64> = {
        let c = gearlube_gpu::config::parse_str(SWEEP, "s.toml").unwrap();
        c.sweep.unwrap().speeds
    };
    assert_eq!(speeds.len(), 10);
    assert_eq!(
        h[..5],
        ["model", "speed_rpm", "viscosity", "film_width", "direction"],
        "{h:?}"
    );
    assert_eq!(rows.len(), 3 * 2 * speeds.len());
    // lanes in order: per viscosity an up lane (speeds rising) then a down
    // lane (falling), every row ok
    for (k, lane) in rows.chunks(speeds.len()).enumerate() {
        let dir = if k % 2 == 0 { "up" } else { "down" };
        let got: Vec<f64> = lane.iter().map(|r| r[1].parse().unwrap()).collect();
        let mut want = speeds.clone();
        if dir == "down" {
            want.reverse();
        }
        assert_eq!(got, want, "lane {k}");
        for r in lane {
            assert_eq!(&r[4], dir, "lane {k}: {r:?}");
            assert_eq!(&r[2], ["0.05", "0.25", "1"][k / 2]);
            assert_eq!(
                r.get(h.iter().position(|x| x == "status").unwrap()),
                Some("ok")
            );
        }
    }
    // the jumps summary: one row per (viscosity), both lanes named
    let (jh, jrows) = records(&d.path().join("s_jumps.csv"));
    assert_eq!(jrows.len(), 3);
    let jc = |n: &str| jh.iter().position(|x| x == n).unwrap();
    for (k, r) in jrows.iter().enumerate() {
        assert_eq!(&r[jc("up_lane")], &(2 * k).to_string());
        assert_eq!(&r[jc("down_lane")], &(2 * k + 1).to_string());
        assert_eq!(&r[jc("speed_points")], "10");
    }
    assert!(d.path().join("s.manifest.json").exists());
    // two shards (of the six lanes) merged: the single run's rows
    for i in 1..=2 {
        ok(bin()
            .args(["sweep"])
            .arg(&cfg)
            .arg("-o")
            .arg(d.path().join(format!("p{i}.csv")))
            .args(["--backend", "gpu", "--shard", &format!("{i}/2")]));
    }
    let merged = d.path().join("m.csv");
    ok(bin()
        .arg("merge")
        .arg(d.path().join("p2.csv"))
        .arg(d.path().join("p1.csv"))
        .arg("-o")
        .arg(&merged));
    assert_eq!(
        std::fs::read(&out).unwrap(),
        std::fs::read(&merged).unwrap()
    );
    // and the jumps: a point's two lanes stay in one shard, named by their
    // index in the whole run
    assert_eq!(
        std::fs::read(d.path().join("s_jumps.csv")).unwrap(),
        std::fs::read(d.path().join("m_jumps.csv")).unwrap(),
        "merged jumps differ from one sweep's"
    );
    // the outputs are protected (a refused command line: exit 2), and
    // --force overwrites them
    let o = run(bin()
        .args(["sweep"])
        .arg(&cfg)
        .arg("-o")
        .arg(&out)
        .args(["--backend", "gpu"]));
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--force"));
}

#[test]
fn sweep_interrupted_resumes_to_the_same_files() {
    let d = tempfile::tempdir().unwrap();
    // more lanes and longer windows so that the interrupt lands mid-run
    let text = SWEEP
        .replace(
            "viscosity = [0.05, 0.25, 1.0]",
            "viscosity = { from = 0.05, to = 1.0, count = 24 }",
        )
        .replace("discard = 4000", "discard = 20000");
    let cfg = write(d.path(), "s.toml", &text);
    let r = interrupt_and_resume(d.path(), "sweep", &cfg, 2, "INT", |o, kept| {
        assert_eq!(o.status.code(), Some(130), "{}", stderr(o));
        assert!(!d.path().join("part.csv").exists() && !d.path().join("part_jumps.csv").exists());
        assert!(
            kept < 48,
            "{kept} of 48 lanes were done before the interrupt"
        );
    });
    assert_eq!(
        std::fs::read(&r.full).unwrap(),
        std::fs::read(&r.part).unwrap()
    );
    assert_eq!(
        std::fs::read(d.path().join("full_jumps.csv")).unwrap(),
        std::fs::read(d.path().join("part_jumps.csv")).unwrap()
    );
    // the kept lanes were reused, not recomputed
    assert_eq!(
        r.resumed_steps,
        r.whole_steps - r.kept as u64 * (r.whole_steps / 48),
        "{} of {} steps redone",
        r.resumed_steps,
        r.whole_steps
    );
}

#[test]
fn bad_sweep_tables_exit_2_and_name_the_key() {
    let d = tempfile::tempdir().unwrap();
    let head = "[simulation]\ndiscard = 10\naverage = 10\n[sweep]\n";
    let cases = [
        (
            "speed_rpm = { from = 2000.0, to = 3000.0, ratio = 1.1 }\ndirections = [\"sideways\"]",
            "[sweep] directions",
        ),
        (
            "speed_rpm = { from = 2000.0, to = 3000.0, ratio = 1.1 }\ndirections = []",
            "[sweep] directions",
        ),
        (
            "speed_rpm = { from = 2000.0, to = 3000.0, ratio = 1.1 }\ndirections = \"up\"",
            "[sweep] directions",
        ),
        (
            "speed_rpm = { from = 2000.0, to = 3000.0, ratio = 1.1 }\noverlap_tolerance = 0.0",
            "[sweep] overlap_tolerance",
        ),
        (
            "speed_rpm = { from = 2000.0, to = 3000.0, ratio = 1.1 }\noverlap_tolerance = -0.1",
            "[sweep] overlap_tolerance",
        ),
        (
            "speed_rpm = { from = 2000.0, to = 3000.0, ratio = 1.1 }\noverlap_tolerance = \"wide\"",
            "[sweep] overlap_tolerance",
        ),
        (
            "speed_rpm = { from = 2000.0, to = 3000.0, ratio = 1.1 }\noverlap_tolerance = nan",
            "[sweep] overlap_tolerance",
        ),
        ("speed_rpm = [2000.0, 3000.0]", "[sweep] speed_rpm"),
        (
            "speed_rpm = { from = 2000.0, to = 3000.0, count = 5 }",
            "[sweep] speed_rpm",
        ),
        ("viscosity = [0.1]", "[sweep] speed_rpm"),
        (
            "speed_rpm = { from = 2000.0, to = 3000.0, ratio = 1.1 }\nspeed = 3",
            "[sweep] speed",
        ),
    ];
    for (i, (body, key)) in cases.iter().enumerate() {
        let cfg = write(d.path(), &format!("b{i}.toml"), &format!("{head}{body}\n"));
        let o = run(bin()
            .args(["sweep"])
            .arg(&cfg)
            .arg("-o")
            .arg(d.path().join(format!("b{i}.csv")))
            .args(["--backend", "cpu"]));
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{body:?}: {e}");
        assert!(
            e.contains(key) && e.contains(&format!("b{i}.toml")),
            "{body:?}: {e}"
        );
        assert_eq!(e.trim().lines().count(), 1, "{e}");
    }
    // a grid config has no [sweep]
    let cfg = write(d.path(), "g.toml", "[grid]\nspeed_rpm = [1000.0]\n");
    let o = run(bin()
        .args(["sweep"])
        .arg(&cfg)
        .arg("-o")
        .arg(d.path().join("g.csv")));
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("[sweep]"));
}

#[test]
fn trace_up_branch_walks_the_sweep_speeds_below() {
    let d = tempfile::tempdir().unwrap();
    let cfg = write(
        d.path(),
        "t.toml",
        "model = \"DNF\"\n[simulation]\ndiscard = 5000\naverage = 1000\n[sweep]\nspeed_rpm = { from = 2000.0, to = 3000.0, ratio = 1.05 }\n",
    );
    let out = d.path().join("t.csv");
    ok(bin()
        .args(["trace"])
        .arg(&cfg)
        .args(["--speed", "2600", "--branch", "up", "--cycles", "5", "-o"])
        .arg(&out));
    let man: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.path().join("t.manifest.json")).unwrap())
            .unwrap();
    assert_eq!(man["trace"]["branch"], "up");
    let path: Vec<f64> = man["trace"]["path_speeds_rpm"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    // every sweep speed below 2600, rising: 2000, 2100, ..., 2552.6
    assert_eq!(path.len(), 6, "{path:?}");
    assert!(
        path.windows(2).all(|w| w[0] < w[1]) && path[5] < 2600.0,
        "{path:?}"
    );
    let (h, rows) = records(&out);
    assert_eq!(h[0], "model");
    // 5 mesh cycles at 2600 rpm: 5 * 60 / (50 * 2600 * 1e-5) = 230.8 -> 231
    assert_eq!(rows.len(), 231);
    assert!(rows.iter().all(|r| &r[0] == "DNF"));
    // and it is the up lane's trajectory, not a start from static
    // equilibrium at 2600 rpm: the two differ (here, by the transient the
    // static start still rings with after its 5000 samples)
    let fresh = d.path().join("t0.csv");
    ok(bin()
        .args(["trace"])
        .arg(&cfg)
        .args(["--speed", "2600", "--cycles", "5", "-o"])
        .arg(&fresh));
    let (_, rows0) = records(&fresh);
    assert_eq!(rows0.len(), 231);
    let dte = |r: &csv::StringRecord| r[3].parse::<f64>().unwrap();
    assert!(rows.iter().zip(&rows0).any(|(a, b)| dte(a) != dte(b)));
}

#[test]
fn check_fails_where_rk4_is_too_coarse() {
    // one RK4 step per 4e-5 s sample: ODTE is off the RK45 reference by
    // more than check's 5e-3 (RK4 is first order at the stiffness jumps);
    // check must say so and exit 1
    let d = tempfile::tempdir().unwrap();
    let cfg = write(
        d.path(),
        "c.toml",
        "model = \"DNF\"\n[simulation]\ndt = 4e-5\nsubsteps = 1\ndiscard = 25000\naverage = 5000\n[grid]\nspeed_rpm = [1217.0, 3011.0]\n",
    );
    let o = run(bin().args(["check"]).arg(&cfg).args(["--samples", "2"]));
    let text = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(1), "{text}{}", stderr(&o));
    assert!(
        stderr(&o).contains("check failed") && stderr(&o).contains("odte"),
        "{}",
        stderr(&o)
    );
    assert!(!text.contains("all within tolerance"), "{text}");
}

fn paper_toml() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/paper.toml")
}

#[test]
fn check_samples_every_model_and_the_range_of_every_axis() {
    let cfg = gearlube_gpu::config::load(&paper_toml()).unwrap();
    let axes = cfg.grid.as_deref().unwrap();
    let all = gearlube_gpu::schedule::grid_lanes(&cfg).unwrap();
    let pick = gearlube_gpu::check::stratified(axes, all.len(), 8);
    assert_eq!(pick.len(), 8);
    let lanes: Vec<_> = pick.iter().map(|&i| &all[i]).collect();
    let mut models: Vec<&str> = lanes.iter().map(|l| l.opt.model.name()).collect();
    models.sort();
    // eight samples of 4 models x 2 viscosities x 8 speeds: each model
    // twice, both viscosities, eight different speeds
    assert_eq!(
        models,
        ["DNF", "DNF", "DWF", "DWF", "MNF", "MNF", "MWF", "MWF"]
    );
    let mut speeds: Vec<f64> = lanes.iter().map(|l| l.speeds[0]).collect();
    speeds.sort_by(f64::total_cmp);
    speeds.dedup();
    assert_eq!(speeds.len(), 8, "{speeds:?}");
    for v in [0.052, 0.25] {
        assert!(lanes.iter().any(|l| l.phys.viscosity == v), "{v}");
    }
    // more samples than instances: every instance once
    let mut every = gearlube_gpu::check::stratified(axes, all.len(), 1000);
    every.sort();
    assert_eq!(every, (0..all.len()).collect::<Vec<_>>());
}

#[test]
fn check_passes_on_the_paper_config_and_fails_on_a_wrong_engine() {
    let o = run(bin().args(["check"]).arg(paper_toml()));
    let text = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(0), "{text}{}", stderr(&o));
    assert!(text.contains("all within tolerance"), "{text}");
    for m in ["DNF", "DWF", "MNF", "MWF"] {
        assert!(text.contains(m), "{m}: {text}");
    }
    // the GPU with a mesh stiffness 1% off (RDTE 5e-4, ODTE 4e-2 away)
    let o = run(bin()
        .args(["check"])
        .arg(paper_toml())
        .env("GEARLUBE_CHECK_SKEW", "mesh_stiffness:1.01"));
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("check failed"), "{}", stderr(&o));
}

#[test]
fn check_marks_chaotic_references_and_compares_their_statistics() {
    // MWF at 10 N m from static equilibrium: chaotic at 1551 and 1629 rpm
    // (RK45 exponent +680 and +1120 1/s), in contact at 6011 rpm
    let d = tempfile::tempdir().unwrap();
    let cfg = write(
        d.path(),
        "c.toml",
        "model = \"MWF\"\n[gear]\ntorque = 10.0\n[simulation]\ndiscard = 30000\naverage = 10000\n[grid]\nspeed_rpm = [1551.3282159785158, 1628.8946267774415, 6011.0]\n",
    );
    let o = run(bin().args(["check"]).arg(&cfg).args(["--samples", "3"]));
    let text = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(0), "{text}{}", stderr(&o));
    // the reference's motion after the bar, the GPU's before it
    assert_eq!(text.matches("| chaotic (").count(), 2, "{text}");
    assert!(text.contains("period-1"), "{text}");
    assert!(text.contains("* chaotic: statistics"), "{text}");
}

#[test]
fn devices_lists_the_software_adapter() {
    let o = ok(bin().arg("devices"));
    let text = String::from_utf8_lossy(&o.stdout);
    let first = text.lines().next().unwrap_or("");
    // the chosen one is marked; lavapipe offers f64
    assert!(first.starts_with('*'), "{text}");
    assert!(text.contains("SHADER_F64"), "{text}");
    if std::env::var("CI").is_ok_and(|v| v == "true") {
        assert!(
            first.contains("llvmpipe")
                && first.contains("Vulkan")
                && first.contains("SHADER_F64 yes"),
            "{text}"
        );
    }
}

#[test]
fn command_line_errors_exit_2() {
    let d = tempfile::tempdir().unwrap();
    let cfg = write(
        d.path(),
        "g.toml",
        "[simulation]\ndiscard = 10\naverage = 10\n[grid]\nspeed_rpm = [1000.0]\n",
    );
    for shard in ["0/3", "4/3", "1/0", "x/2", "2"] {
        let o = run(bin()
            .args(["grid"])
            .arg(&cfg)
            .args(["--backend", "cpu", "--shard", shard, "-o"])
            .arg(d.path().join("x.csv")));
        assert_eq!(o.status.code(), Some(2), "--shard {shard}: {}", stderr(&o));
        assert!(stderr(&o).contains("--shard"), "{}", stderr(&o));
    }
    let o = run(bin()
        .args(["grid"])
        .arg(&cfg)
        .args(["--backend", "quantum"]));
    assert_eq!(o.status.code(), Some(2));
    let o = run(bin().arg("frobnicate"));
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn chunk_samples_beyond_the_loop_cap_is_a_config_error() {
    let d = tempfile::tempdir().unwrap();
    // sample-locked at three substeps a sample costs 3 loop iterations (one
    // per leg): 30,000 samples in a dispatch are 90,000, past lavapipe's
    // 65,535
    let cfg = write(
        d.path(),
        "c.toml",
        "model = \"DNF\"\n[simulation]\ndiscard = 20000\naverage = 10000\nchunk_samples = 30000\nsubsteps = 3\nstepping = \"sample-locked\"\ncontact_events = \"stepped\"\n[grid]\nspeed_rpm = [1217.0]\n",
    );
    // refused before anything runs, on either backend
    for backend in ["cpu", "gpu"] {
        let o = run(bin()
            .args(["grid"])
            .arg(&cfg)
            .args(["--backend", backend, "-o"])
            .arg(d.path().join("x.csv")));
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{backend}: {e}");
        assert!(
            e.contains("[simulation] chunk_samples") && e.contains("30000"),
            "{e}"
        );
    }
    // the guard behind it: let the chunk through (GEARLUBE_UNSAFE_CHUNK, as
    // examples/capprobe.rs does) and the driver stops the invocation at its
    // cap; the instance did not finish its samples, and that is an error,
    // never a row
    let out = d.path().join("y.csv");
    let o = run(bin()
        .env("GEARLUBE_UNSAFE_CHUNK", "1")
        .args(["grid"])
        .arg(&cfg)
        .args(["--backend", "gpu", "-o"])
        .arg(&out));
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert!(e.contains("did not finish"), "{e}");
    assert!(!out.exists());
}

#[test]
fn diagnostics_columns_sections_file_and_period_map() {
    let d = tempfile::tempdir().unwrap();
    let cfg = write(
        d.path(),
        "g.toml",
        "model = \"DNF\"\n[simulation]\nstepping = \"mesh-locked\"\ndiscard = 20000\naverage = 2000\n[diagnostics]\npoincare_points = 16\nharmonics = [1, 2.5]\nlyapunov = true\n[grid]\nspeed_rpm = [1217.0, 3011.0, 6011.0]\ntorque = [100.0, 150.0]\n",
    );
    let out = d.path().join("g.csv");
    let o = ok(bin()
        .args(["grid"])
        .arg(&cfg)
        .args(["--backend", "gpu", "--poincare", "--plot", "-o"])
        .arg(&out));
    let (h, rows) = records(&out);
    let c = |n: &str| {
        h.iter()
            .position(|x| x == n)
            .unwrap_or_else(|| panic!("no column {n} in {h:?}"))
    };
    // after max_torque: period, spread, the exponent, the motion's class,
    // amp_<k> as the config writes k
    assert_eq!(
        h[c("max_torque") + 1..c("status")],
        [
            "period",
            "poincare_spread",
            "lyapunov",
            "motion",
            "amp_1",
            "amp_2.5"
        ]
    );
    for r in &rows {
        // permanent contact, mesh-locked: period 1, contracting
        assert_eq!(&r[c("period")], "1", "{r:?}");
        assert_eq!(&r[c("motion")], "period-1", "{r:?}");
        assert!(r[c("lyapunov")].parse::<f64>().unwrap() < -1000.0, "{r:?}");
        assert!(r[c("amp_1")].parse::<f64>().unwrap() > 1e-7, "{r:?}");
        // f32 results written as f32: no more than 9 significant digits
        let m = r[c("odte")]
            .split('e')
            .next()
            .unwrap()
            .replace(['.', '-'], "");
        assert!(m.len() <= 9, "{}", &r[c("odte")]);
    }
    // the kept section points: 16 per row, the row's axes, cycle, dte, rate
    let (ph, prows) = records(&d.path().join("g_poincare.csv"));
    assert_eq!(
        ph,
        [
            "model",
            "speed_rpm",
            "viscosity",
            "film_width",
            "torque",
            "cycle",
            "dte",
            "dte_rate"
        ]
    );
    assert_eq!(prows.len(), 6 * 16);
    assert!(
        prows
            .iter()
            .all(|r| (1..=16).contains(&r[5].parse::<u32>().unwrap()))
    );
    // a period map of speed x torque
    assert!(stderr(&o).contains("g_period.png"), "{}", stderr(&o));
    let b = std::fs::read(d.path().join("g_period.png")).unwrap();
    assert_eq!(&b[..8], b"\x89PNG\r\n\x1a\n");
    // the diagnostics off: the moments' columns only
    let off = write(
        d.path(),
        "o.toml",
        "[simulation]\ndiscard = 100\naverage = 100\n[diagnostics]\npoincare_points = 0\nharmonics = []\n[grid]\nspeed_rpm = [1217.0]\n",
    );
    ok(bin()
        .args(["grid"])
        .arg(&off)
        .args(["--backend", "cpu", "-o"])
        .arg(d.path().join("o.csv")));
    let (h, _) = records(&d.path().join("o.csv"));
    assert_eq!(
        h[h.len() - 3..],
        ["max_torque", "status", "diverged_sample"]
    );
}

#[test]
fn bad_diagnostics_and_stepping_exit_2_and_name_the_key() {
    let d = tempfile::tempdir().unwrap();
    let cases = [
        (
            "[simulation]\nstepping = \"cycle-locked\"",
            "[simulation] stepping",
        ),
        (
            "[diagnostics]\npoincare_points = 1",
            "[diagnostics] poincare_points",
        ),
        (
            "[diagnostics]\npoincare_points = 257",
            "[diagnostics] poincare_points",
        ),
        (
            "[diagnostics]\npoincare_points = -3",
            "[diagnostics] poincare_points",
        ),
        (
            "[diagnostics]\nharmonics = [0.3]",
            "[diagnostics] harmonics",
        ),
        (
            "[diagnostics]\nharmonics = [9.0]",
            "[diagnostics] harmonics",
        ),
        (
            "[diagnostics]\nharmonics = [0.0]",
            "[diagnostics] harmonics",
        ),
        (
            "[diagnostics]\nharmonics = [1, 1]",
            "[diagnostics] harmonics",
        ),
        (
            "[diagnostics]\nharmonics = [0.25, 0.5, 1, 2, 3, 4, 5, 6, 7]",
            "[diagnostics] harmonics",
        ),
        ("[diagnostics]\nharmonics = 1", "[diagnostics] harmonics"),
        (
            "[diagnostics]\nlyapunov_points = 3",
            "[diagnostics] lyapunov_points",
        ),
        ("[diagnostics]\nlyapunov = 1", "[diagnostics] lyapunov"),
        (
            "[diagnostics]\nlyapunov_offset = 0.0",
            "[diagnostics] lyapunov_offset",
        ),
        (
            "[diagnostics]\nlyapunov_offset = 1e-3",
            "[diagnostics] lyapunov_offset",
        ),
    ];
    for (i, (body, key)) in cases.iter().enumerate() {
        let cfg = write(
            d.path(),
            &format!("b{i}.toml"),
            &format!("{body}\n[grid]\nspeed_rpm = [1000.0]\n"),
        );
        let o = run(bin()
            .args(["grid"])
            .arg(&cfg)
            .args(["--backend", "cpu", "-o"])
            .arg(d.path().join(format!("b{i}.csv"))));
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{body:?}: {e}");
        assert!(e.contains(key), "{body:?}: {e}");
        assert_eq!(e.trim().lines().count(), 1, "{e}");
    }
}
