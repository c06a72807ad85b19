//! The command line end to end: grid on both backends, the manifest, config
//! errors (exit status 2, the key named), a 100,000-instance grid on the
//! software adapter, and `check`.

// `!(x <= tol)` is how these tests say "beyond the tolerance, or NaN": a
// NaN must fail, which `x > tol` would let through.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

mod common;
use common::*;
use std::path::{Path, PathBuf};

fn tmp() -> tempfile::TempDir {
    tempfile::tempdir().unwrap()
}

const SMALL: &str = r#"
model = "MWF"
[simulation]
discard = 20000
average = 4000
[grid]
speed_rpm = [1217.0, 3011.0, 5981.0]
viscosity = [0.052, 0.25]
model = ["DNF", "MWF"]
torque = [150.0, 100.0]
"#;

fn out_path(dir: &Path, backend: &str) -> PathBuf {
    dir.join(format!("{backend}.csv"))
}

fn header_of(path: &Path) -> Vec<String> {
    let mut r = csv::Reader::from_path(path).unwrap();
    r.headers().unwrap().iter().map(String::from).collect()
}

fn rows(path: &Path) -> Vec<csv::StringRecord> {
    let mut r = csv::Reader::from_path(path).unwrap();
    r.records().map(|x| x.unwrap()).collect()
}

#[test]
fn grid_writes_csv_and_manifest_on_both_backends() {
    let d = tmp();
    let cfg = write(d.path(), "small.toml", SMALL);
    let mut out = vec![];
    for backend in ["cpu", "gpu"] {
        let csv_path = d.path().join(format!("{backend}.csv"));
        let o = bin()
            .args(["grid"])
            .arg(&cfg)
            .arg("-o")
            .arg(&csv_path)
            .args(["--backend", backend])
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "{backend}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let mut r = csv::Reader::from_path(&csv_path).unwrap();
        let header: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
        assert_eq!(
            header.join(","),
            "model,speed_rpm,viscosity,film_width,torque,rdte,odte,dte_mean,dte_std,dte_min,dte_max,separated_fraction,back_contact_fraction,min_film,max_fen,max_fhn,max_torque,period,poincare_spread,motion,amp_0.5,amp_1,amp_2,amp_3,status,diverged_sample"
        );
        let rs = rows(&csv_path);
        assert_eq!(rs.len(), 3 * 2 * 2 * 2, "Cartesian product of the axes");
        let st = header.iter().position(|h| h == "status").unwrap();
        assert!(rs.iter().all(|r| &r[st] == "ok"));
        let man: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(d.path().join(format!("{backend}.manifest.json"))).unwrap(),
        )
        .unwrap();
        assert_eq!(man["backend"], backend);
        for key in [
            "resolved",
            "substeps",
            "wall_time_s",
            "instance_steps_per_s",
            "version",
            "precision",
        ] {
            assert!(!man[key].is_null(), "manifest lacks {key}");
        }
        assert!(
            man["substeps"][0]["reason"]
                .as_str()
                .unwrap()
                .contains("dt")
        );
        if backend == "gpu" {
            assert!(man["adapter"]["name"].as_str().unwrap().len() > 1);
        }
        out.push(rs);
    }
    // GPU f32 against CPU f64 RK4, same substeps, periodic points: f32
    // rounding only (tests/gpu_kernel.rs measures it on 78 points). RDTE on
    // its deviation from static equilibrium relative to the motion's peak
    // to peak (the ~205 um of backlash and deflection are exact on both
    // sides), ODTE relative; ~10x the worst measured here [printed].
    let col = |h: &str| {
        header_of(&out_path(d.path(), "cpu"))
            .iter()
            .position(|x| x == h)
            .unwrap()
    };
    let (rdte, odte, lo, hi) = (col("rdte"), col("odte"), col("dte_min"), col("dte_max"));
    let (mut wr, mut wo) = (0.0f64, 0.0f64);
    for (c, g) in out[0].iter().zip(&out[1]) {
        let f = |r: &csv::StringRecord, k: usize| r[k].parse::<f64>().unwrap();
        let p2p = f(c, hi) - f(c, lo);
        wr = wr.max((f(g, rdte) - f(c, rdte)).abs() / p2p);
        wo = wo.max((f(g, odte) / f(c, odte) - 1.0).abs());
    }
    eprintln!("GPU f32 vs CPU f64: RDTE {wr:.2e} of the peak to peak, ODTE {wo:.2e}");
    // [RDTE 5.7e-6: one f32 ulp of RDTE, 1.5e-11 m of ~205 um, against a
    // peak to peak of ~2.5 um, is already 6e-6; ODTE 1.4e-7; the 24 points
    // of SMALL]
    assert!(wr <= 3e-5 && wo <= 1.5e-6, "RDTE {wr:e}, ODTE {wo:e}");
    // refuses to overwrite without --force
    let o = bin()
        .args(["grid"])
        .arg(&cfg)
        .arg("-o")
        .arg(d.path().join("cpu.csv"))
        .args(["--backend", "cpu"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--force"));
}

/// (config text, the key the message must name)
const BAD: &[(&str, &str)] = &[
    ("modle = \"MWF\"\n[grid]\nspeed_rpm=[1000.0]", "modle"),
    ("model = \"XYZ\"\n[grid]\nspeed_rpm=[1000.0]", "model"),
    (
        "[lubricant]\nviscosity = -1.0\n[grid]\nspeed_rpm=[1000.0]",
        "[lubricant] viscosity",
    ),
    (
        "[lubricant]\nviscosity = \"thick\"\n[grid]\nspeed_rpm=[1000.0]",
        "[lubricant] viscosity",
    ),
    (
        "[lubricant]\nviscosity = nan\n[grid]\nspeed_rpm=[1000.0]",
        "[lubricant] viscosity",
    ),
    (
        "[lubricant]\nviscosity = inf\n[grid]\nspeed_rpm=[1000.0]",
        "[lubricant] viscosity",
    ),
    (
        "[lubricant]\nfilm_width = 0.0\n[grid]\nspeed_rpm=[1000.0]",
        "[lubricant] film_width",
    ),
    (
        "[lubricant]\nroughness = 3e-4\n[grid]\nspeed_rpm=[1000.0]",
        "[lubricant] roughness",
    ),
    (
        "[lubricant]\nfilms = \"left\"\n[grid]\nspeed_rpm=[1000.0]",
        "[lubricant] films",
    ),
    (
        "[lubricant]\nfilm_in_contact = 1\n[grid]\nspeed_rpm=[1000.0]",
        "[lubricant] film_in_contact",
    ),
    (
        "[gear]\ncontact_ratio = 2.5\n[grid]\nspeed_rpm=[1000.0]",
        "[gear] contact_ratio",
    ),
    (
        "[gear]\ncontact_ratio = 0.9\n[grid]\nspeed_rpm=[1000.0]",
        "[gear] contact_ratio",
    ),
    (
        "[gear]\nmesh_stiffness = 0\n[grid]\nspeed_rpm=[1000.0]",
        "[gear] mesh_stiffness",
    ),
    (
        "[gear]\ninertia_pinion = -1e-3\n[grid]\nspeed_rpm=[1000.0]",
        "[gear] inertia_pinion",
    ),
    (
        "[gear]\nbase_radius_gear = 0.0\n[grid]\nspeed_rpm=[1000.0]",
        "[gear] base_radius_gear",
    ),
    (
        "[gear]\nface_width = -0.02\n[grid]\nspeed_rpm=[1000.0]",
        "[gear] face_width",
    ),
    (
        "[gear]\nteeth_pinion = 50.5\n[grid]\nspeed_rpm=[1000.0]",
        "[gear] teeth_pinion",
    ),
    (
        "[gear]\nwhatever = 1\n[grid]\nspeed_rpm=[1000.0]",
        "[gear] whatever",
    ),
    (
        "[simulation]\ndt = 0.0\n[grid]\nspeed_rpm=[1000.0]",
        "[simulation] dt",
    ),
    (
        "[simulation]\ndiscard = -5\n[grid]\nspeed_rpm=[1000.0]",
        "[simulation] discard",
    ),
    (
        "[simulation]\naverage = 0\ndiscard = 0\n[grid]\nspeed_rpm=[1000.0]",
        "[simulation] average",
    ),
    (
        "[simulation]\nsubsteps = \"many\"\n[grid]\nspeed_rpm=[1000.0]",
        "[simulation] substeps",
    ),
    (
        "[simulation]\ncontact_profile = \"sine\"\n[grid]\nspeed_rpm=[1000.0]",
        "[simulation] contact_profile",
    ),
    (
        "[simulation]\nprecision = \"f16\"\n[grid]\nspeed_rpm=[1000.0]",
        "[simulation] precision",
    ),
    ("[grid]\nspeed_rpm = []", "[grid] speed_rpm"),
    (
        "[grid]\nspeed_rpm = { from = 7000.0, to = 1000.0, count = 3 }",
        "[grid] speed_rpm",
    ),
    (
        "[grid]\nspeed_rpm = { from = 1000.0, to = 7000.0, ratio = 0.9 }",
        "[grid] speed_rpm.ratio",
    ),
    (
        "[grid]\nspeed_rpm = [1000.0]\nviscosity = { from = 0.1, to = 1.0, ratio = 1.0 }",
        "[grid] viscosity.ratio",
    ),
    ("[grid]\nspeed_rpm = [-1000.0]", "[grid] speed_rpm"),
    ("[grid]\nspeed_rpm = [1e7]", "[grid] speed_rpm"),
    (
        "[grid]\nspeed_rpm = [1000.0]\ncolour = [1.0]",
        "[grid] colour",
    ),
    (
        "[grid]\nspeed_rpm = [1000.0]\nviscosity = [0.1, -0.2]",
        "[grid] viscosity",
    ),
    ("[grid]\nviscosity = [0.1]", "[grid] speed_rpm"),
    ("[grid\nspeed_rpm = [1000.0]", "line 1"),
    (
        "[gear]\npitch_point = 1.0\n[grid]\nspeed_rpm=[1000.0]",
        "[gear] pitch_point",
    ),
];

#[test]
fn bad_configs_exit_2_and_name_the_key() {
    let d = tmp();
    for (i, (text, key)) in BAD.iter().enumerate() {
        let cfg = write(d.path(), &format!("bad{i}.toml"), text);
        let o = bin()
            .args(["grid"])
            .arg(&cfg)
            .arg("-o")
            .arg(d.path().join(format!("o{i}.csv")))
            .args(["--backend", "cpu"])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(
            o.status.code(),
            Some(2),
            "config {i} ({text:?}) gave {:?}: {err}",
            o.status
        );
        assert!(
            err.contains(key),
            "config {i}: message does not name {key:?}: {err}"
        );
        assert!(
            err.contains(&format!("bad{i}.toml")),
            "config {i}: message does not name the file: {err}"
        );
        assert_eq!(
            err.trim().lines().count(),
            1,
            "config {i}: not one line: {err}"
        );
        assert!(!err.contains("panicked"), "{err}");
    }
    let o = bin()
        .args(["grid", "/nonexistent/x.toml"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("/nonexistent/x.toml"));
}

#[test]
fn hundred_thousand_instances_on_the_software_adapter() {
    let d = tmp();
    // 100 speeds x 250 viscosities x 4 models = 100,000 instances, short window
    let cfg = write(
        d.path(),
        "big.toml",
        "[simulation]\ndiscard = 150\naverage = 50\nsubsteps = 1\n[grid]\nspeed_rpm = { from = 1000.0, to = 7000.0, count = 100 }\nviscosity = { from = 0.02, to = 5.2, count = 250 }\nmodel = [\"DNF\", \"DWF\", \"MNF\", \"MWF\"]\n",
    );
    let out = d.path().join("big.csv");
    let o = bin()
        .args(["grid"])
        .arg(&cfg)
        .arg("-o")
        .arg(&out)
        .args(["--backend", "gpu"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rs = rows(&out);
    assert_eq!(rs.len(), 100_000);
    let h = header_of(&out);
    let col = |name: &str| h.iter().position(|x| x == name).unwrap();
    let (first, last) = (col("rdte"), col("max_torque"));
    for r in &rs {
        assert_eq!(&r[col("status")], "ok", "{r:?}");
        for c in first..=last {
            assert!(r[c].parse::<f64>().unwrap().is_finite(), "{r:?}");
        }
    }
    // every row is the instance it says it is, in the order of the lanes
    // (the Cartesian product, speed slowest), and a spread sample of them
    // is what the CPU's f64 RK4 computes for that instance
    let text = std::fs::read_to_string(&cfg).unwrap();
    let c = gearlube_gpu::config::parse_str(&text, "big.toml").unwrap();
    let lanes = gearlube_gpu::schedule::grid_lanes(&c).unwrap();
    assert_eq!(lanes.len(), rs.len());
    for (l, r) in lanes.iter().zip(&rs) {
        assert_eq!(&r[0], l.opt.model.name());
        assert_eq!(r[1].parse::<f64>().unwrap(), l.speeds[0]);
        assert_eq!(r[2].parse::<f64>().unwrap(), l.phys.viscosity);
    }
    let pick: Vec<usize> = (0..500).map(|k| k * 199 + 17).collect();
    let sub: Vec<_> = pick.iter().map(|&i| lanes[i].clone()).collect();
    let cpu = gearlube_gpu::engine::execute(&sub, &c.sim, None, &|_, _| {}, &|| false).unwrap();
    // worst (RDTE, ODTE) without friction and with it
    let mut w = [[0.0f64; 2]; 2];
    for (&i, row) in pick.iter().zip(&cpu.rows) {
        let m = &row[0].m;
        let g = |k: usize| rs[i][k].parse::<f64>().unwrap();
        let f = lanes[i].opt.model.has_friction() as usize;
        // RDTE on its deviation, relative to the peak to peak; ODTE relative
        w[f][0] = w[f][0].max((g(col("rdte")) - m.rdte).abs() / (m.dte_max - m.dte_min));
        w[f][1] = w[f][1].max((g(col("odte")) / m.odte - 1.0).abs());
        // sample counts: one sample of 50 at most may sit on the other side
        assert!(
            (g(col("separated_fraction")) - m.separated_fraction).abs() <= 1.5 / 50.0,
            "{:?} vs {m:?}",
            rs[i]
        );
    }
    eprintln!(
        "500 rows against CPU f64 RK4 (RDTE of the peak to peak, ODTE): no friction {:.2e} {:.2e}, friction {:.2e} {:.2e}",
        w[0][0], w[0][1], w[1][0], w[1][1]
    );
    // f32 rounding on a short window, transients included (all 200 samples
    // are the first of the run), ~10x the worst: without friction [RDTE
    // 9.7e-6, near one f32 ulp of RDTE against the peak to peak; ODTE
    // 9.9e-7]. With friction [7.9e-4, 3.9e-3, DWF and MWF at 3000 rpm, a
    // speed where a cycle is 40 samples and one RK4 stage per cycle lands on
    // the pitch point itself: f32 and f64 see opposite signs of a vanishing
    // u_s there, a one-stage jump of 2 μ F_en repeated every cycle]
    assert!(w[0][0] <= 1e-4 && w[0][1] <= 1e-5, "{w:?}");
    assert!(w[1][0] <= 8e-3 && w[1][1] <= 4e-2, "{w:?}");
}

#[test]
fn check_compares_gpu_with_rk45_on_periodic_points() {
    let d = tmp();
    let cfg = write(
        d.path(),
        "c.toml",
        "[grid]\nspeed_rpm = [1217.0, 3011.0, 5981.0]\nmodel = [\"DNF\", \"MWF\"]\nviscosity = [0.052, 0.25]\n",
    );
    let o = bin()
        .args(["check"])
        .arg(&cfg)
        .args(["--samples", "12"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(text.contains("all within tolerance"), "{text}");
}

#[test]
fn gpu_backend_with_unknown_adapter_fails_clearly() {
    let d = tmp();
    let cfg = write(d.path(), "s.toml", "[grid]\nspeed_rpm = [1217.0]\n");
    let o = bin()
        .args(["grid"])
        .arg(&cfg)
        .arg("-o")
        .arg(d.path().join("x.csv"))
        .args(["--backend", "gpu", "--adapter", "no-such-card"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("no adapter matches"));
}

#[test]
fn f64_on_an_adapter_without_shader_f64_is_a_config_error() {
    // wgpu's GL backend on llvmpipe has no SHADER_F64 (GPU-NOTES.md)
    let d = tmp();
    let cfg = write(
        d.path(),
        "f64.toml",
        "[simulation]\nprecision = \"f64\"\ndiscard = 100\naverage = 100\n[grid]\nspeed_rpm = [1217.0]\n",
    );
    let o = bin()
        .env("WGPU_BACKEND", "gl")
        .args(["grid"])
        .arg(&cfg)
        .arg("-o")
        .arg(d.path().join("x.csv"))
        .args(["--backend", "gpu"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !err.contains("no GPU adapter") && !err.contains("no adapter matches"),
        "this test needs wgpu's GL backend on Mesa's llvmpipe, i.e. Mesa's EGL \
         (Debian: apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri; scripts/test.sh \
         installs them as root): {err}"
    );
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("[simulation] precision") && err.contains("SHADER_F64"),
        "{err}"
    );
    // and the same config runs in f64 on lavapipe, which has it
    let o = bin()
        .args(["grid"])
        .arg(&cfg)
        .arg("-o")
        .arg(d.path().join("y.csv"))
        .args(["--backend", "gpu"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn auto_falls_back_to_the_cpu_unless_a_gpu_is_required() {
    // WGPU_BACKEND=dx12 on Linux: an instance with no adapter at all
    let d = tmp();
    let cfg = write(
        d.path(),
        "auto.toml",
        "[simulation]\ndiscard = 100\naverage = 100\n[grid]\nspeed_rpm = [1217.0]\n",
    );
    let run = |require: bool| {
        let mut c = bin();
        c.env("WGPU_BACKEND", "dx12")
            .env_remove("GEARLUBE_REQUIRE_GPU")
            .args(["grid"])
            .arg(&cfg)
            .arg("-o")
            .arg(d.path().join(format!("auto-{require}.csv")))
            .args(["--backend", "auto"]);
        if require {
            c.env("GEARLUBE_REQUIRE_GPU", "1");
        }
        c.output().unwrap()
    };
    let o = run(false);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert_eq!(
        err.lines()
            .filter(|l| l.starts_with("warning: no GPU adapter"))
            .count(),
        1,
        "one warning line: {err}"
    );
    let o = run(true);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "must fail: {err}");
    assert!(err.contains("GEARLUBE_REQUIRE_GPU"), "{err}");
    assert!(!d.path().join("auto-true.csv").exists());
}

/// An explicit `substeps` that breaks the bound of many parameter sets is
/// one warning line with the count and the range, on stderr and in the
/// manifest, not one line per set.
#[test]
fn substep_warnings_are_summarised() {
    let d = tmp();
    let cfg = write(
        d.path(),
        "w.toml",
        "model = \"MWF\"\n[simulation]\ndiscard = 200\naverage = 100\nsubsteps = 1\n\
         [grid]\nspeed_rpm = [3000.0, 4000.0]\nviscosity = { from = 0.5, to = 4.0, count = 16 }\n",
    );
    let out = d.path().join("w.csv");
    let err = ok(bin()
        .arg("grid")
        .arg(&cfg)
        .arg("-o")
        .arg(&out)
        .args(["--backend", "cpu"]));
    let lines: Vec<&str> = err
        .lines()
        .filter(|l| l.starts_with("warning: substeps"))
        .collect();
    assert_eq!(lines.len(), 1, "{err}");
    assert!(
        lines[0].contains("substeps = 1 leaves dt_sub·|λ| = 1.04–1.47 above 1")
            && lines[0].contains("in 6 of 16 parameter sets")
            && lines[0].contains("\"auto\" would choose 2"),
        "{err}"
    );
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.path().join("w.manifest.json")).unwrap())
            .unwrap();
    // (stderr and the manifest may also count chattering steps at 4000
    // rpm, which are not a substeps warning)
    let sub: Vec<&str> = m["warnings"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|w| w.as_str())
        .filter(|w| w.starts_with("substeps"))
        .collect();
    assert_eq!(
        sub,
        [lines[0].trim_start_matches("warning: ")],
        "{}",
        m["warnings"]
    );
}

/// An output that is already there, kept without `--force`, and an
/// interrupted run's checkpoint, kept without `--resume` or `--force`: a
/// command line refused before anything runs, exit 2 as the README says of
/// one, naming the option that would let it through; the file untouched.
#[test]
fn an_existing_output_is_a_refused_command_line() {
    let d = tmp();
    let cfg = write(
        d.path(),
        "tiny.toml",
        "model = \"DNF\"\n[simulation]\ndiscard = 200\naverage = 200\n[grid]\nspeed_rpm = [3011.0]\n[sweep]\nspeed_rpm = { from = 3000.0, to = 3100.0, ratio = 1.1 }\n",
    );
    let shard = d.path().join("shard.csv");
    ok(bin().arg("grid").arg(&cfg).arg("-o").arg(&shard).args([
        "--backend",
        "cpu",
        "--shard",
        "1/1",
    ]));
    let taken = d.path().join("taken.csv");
    let refused = |args: &[&str], file: &Path, needle: &str| {
        std::fs::write(file, "kept\n").unwrap();
        let mut c = bin();
        c.arg(args[0]);
        if args[0] == "merge" {
            c.arg(&shard);
        } else {
            c.arg(&cfg);
        }
        let o = c.args(&args[1..]).arg("-o").arg(&taken).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {needle:?} not in {err}");
        assert_eq!(std::fs::read(file).unwrap(), b"kept\n", "{args:?}");
        std::fs::remove_file(file).unwrap();
    };
    for args in [
        &["grid", "--backend", "cpu"][..],
        &["sweep", "--backend", "cpu"],
        &["trace", "--speed", "3011"],
        &[
            "basins",
            "--speed",
            "3011",
            "--resolution",
            "2",
            "--backend",
            "cpu",
        ],
        &[
            "orbit",
            "--speed",
            "3011",
            "--backend",
            "cpu",
            "--period",
            "1",
        ],
        &["merge"],
    ] {
        refused(args, &taken, "--force");
    }
    // a sweep's jumps file is one of its outputs too
    refused(
        &["sweep", "--backend", "cpu"],
        &d.path().join("taken_jumps.csv"),
        "--force",
    );
    // an interrupted run's checkpoint
    for command in ["grid", "sweep"] {
        refused(
            &[command, "--backend", "cpu"],
            &d.path().join("taken.checkpoint"),
            "--resume",
        );
    }
}
