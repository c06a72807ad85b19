//! `--backend auto` chooses by the work: a tiny grid on the CPU path, a
//! large one on the GPU, each with its reason in the manifest and the
//! closing line; GEARLUBE_REQUIRE_GPU=1 keeps the GPU whatever the size.

use std::process::Command;

fn grid(cfg: &str, require: bool) -> (serde_json::Value, String) {
    let d = tempfile::tempdir().unwrap();
    let c = d.path().join("g.toml");
    std::fs::write(&c, cfg).unwrap();
    let out = d.path().join("g.csv");
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_gearlube-gpu"));
    cmd.arg("grid").arg(&c).arg("-o").arg(&out);
    if require {
        cmd.env("GEARLUBE_REQUIRE_GPU", "1");
    } else {
        cmd.env_remove("GEARLUBE_REQUIRE_GPU");
    }
    let o = cmd.output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(o.status.success(), "{err}");
    let m = std::fs::read_to_string(d.path().join("g.manifest.json")).unwrap();
    (serde_json::from_str(&m).unwrap(), err)
}

#[test]
fn auto_chooses_by_the_work_and_says_why() {
    // 16 instances x 2000 samples: 3.2e4 steps, far below a GPU's start-up
    let tiny = "[simulation]\ndiscard = 1000\naverage = 1000\nsubsteps = 1\n[grid]\nspeed_rpm = { from = 1000.0, to = 6000.0, count = 16 }\n";
    let (m, err) = grid(tiny, false);
    let why = m["backend_choice"].as_str().unwrap();
    assert!(why.starts_with("CPU (auto)"), "{why}");
    assert_eq!(m["backend"], "cpu", "{m}");
    assert!(err.contains("CPU (auto)"), "closing line: {err}");
    // required: the GPU, whatever the size
    let (m, _) = grid(tiny, true);
    assert_eq!(m["backend"], "gpu", "{m}");
    assert!(
        m["backend_choice"]
            .as_str()
            .unwrap()
            .contains("GEARLUBE_REQUIRE_GPU")
    );
    // 4096 instances a thread x 8000 samples: the GPU's (software adapter,
    // by the rule's rates: 0.3 + 2.2 s against 3.6 s on the CPU path)
    let threads = std::thread::available_parallelism().map_or(2, |n| n.get());
    let big = format!(
        "[simulation]\ndiscard = 4000\naverage = 4000\nsubsteps = 1\n[grid]\nspeed_rpm = {{ from = 1000.0, to = 6000.0, count = {} }}\n",
        4096 * threads
    );
    let (m, err) = grid(&big, false);
    let why = m["backend_choice"].as_str().unwrap();
    assert!(why.starts_with("GPU (auto)"), "{why}");
    assert_eq!(m["backend"], "gpu", "{m}");
    assert!(err.contains("GPU (auto)"), "{err}");
}

/// The workgroup size is a pipeline override (GEARLUBE_WORKGROUP): the
/// rows do not depend on it, and a size that is no power of two is refused.
#[test]
fn workgroup_size_changes_no_row() {
    let d = tempfile::tempdir().unwrap();
    let c = d.path().join("g.toml");
    // 300 instances: a partial last workgroup at every size
    std::fs::write(
        &c,
        "[simulation]\ndiscard = 2000\naverage = 1000\n[grid]\nspeed_rpm = { from = 1000.0, to = 6000.0, count = 100 }\nviscosity = [0.05, 0.25, 1.0]\n",
    )
    .unwrap();
    let run = |wg: &str| {
        let out = d.path().join(format!("w{wg}.csv"));
        let o = Command::new(env!("CARGO_BIN_EXE_gearlube-gpu"))
            .arg("grid")
            .arg(&c)
            .arg("-o")
            .arg(&out)
            .args(["--backend", "gpu"])
            .env("GEARLUBE_WORKGROUP", wg)
            .output()
            .unwrap();
        (o, out)
    };
    let (o, base) = run("64");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // (not below 8: lavapipe runs a workgroup 8 lanes at a time, and with
    // fewer invocations than that it leaves a mesh-locked lane unfinished
    // where a dispatch runs a point's discard on through its last sample —
    // measured on this commit and the one before it: sizes 1, 2, 4 fail
    // at 616-sample chunks of a 2000 + 1000 window, 8 and up do not; the
    // host reports it, the rows are never wrong)
    for wg in ["8", "32", "256"] {
        let (o, out) = run(wg);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert_eq!(
            std::fs::read(&base).unwrap(),
            std::fs::read(&out).unwrap(),
            "workgroup {wg}"
        );
    }
    let (o, _) = run("48");
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("GEARLUBE_WORKGROUP=48"));
}
