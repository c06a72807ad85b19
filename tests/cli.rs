//! The command line end to end: grid on both backends, the manifest, config
//! errors (exit status 2, the key named), a 100,000-instance grid on the
//! software adapter, and `check`.

use std::path::{Path, PathBuf};
use std::process::Command;

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_gearlube-gpu"));
    gearlube_gpu::gpu::context::quiet_loader();
    c.env(
        "XDG_RUNTIME_DIR",
        std::env::var_os("XDG_RUNTIME_DIR").unwrap(),
    );
    c
}

fn tmp() -> tempfile::TempDir {
    tempfile::tempdir().unwrap()
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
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
            "model,speed_rpm,viscosity,film_width,torque,rdte,odte,dte_mean,dte_std,dte_min,dte_max,separated_fraction,back_contact_fraction,min_film,max_fen,max_fhn,max_torque,status,diverged_sample"
        );
        let rs = rows(&csv_path);
        assert_eq!(rs.len(), 3 * 2 * 2 * 2, "Cartesian product of the axes");
        assert!(rs.iter().all(|r| &r[17] == "ok"));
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
    // GPU f32 against CPU f64 RK4, same substeps: periodic points (tolerances
    // as in tests/gpu_kernel.rs: f32 rounding only)
    for (a, b) in out[0].iter().zip(&out[1]) {
        for (col, tol) in [(5usize, 1e-5), (6, 2e-3)] {
            let (x, y): (f64, f64) = (a[col].parse().unwrap(), b[col].parse().unwrap());
            assert!((x / y - 1.0).abs() < tol, "{:?} vs {:?}", a, b);
        }
    }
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
    for r in &rs {
        assert_eq!(&r[16], "ok", "{r:?}");
        for c in 4..16 {
            assert!(r[c].parse::<f64>().unwrap().is_finite(), "{r:?}");
        }
    }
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
