//! `bench --json` on the software adapter: valid JSON with the fields the
//! README documents, in agreement with the table printed beside it; and
//! `scripts/gpu-report.sh` at its small sizes, every part in its folder.

use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_gearlube-gpu"))
}

/// The fields the README's "bench" section lists, per entry.
const FIELDS: [&str; 21] = [
    "model",
    "stepping",
    "contact_events",
    "grid",
    "instances",
    "samples",
    "backend",
    "precision",
    "instances_run",
    "repeats",
    "wall_s_min",
    "wall_s_median",
    "instance_steps",
    "steps_per_s",
    "steps_per_s_median",
    "flops_per_step_min",
    "flops_per_step_max",
    "gflops_min",
    "gflops_max",
    "vs_cpu",
    "vs_stepped",
];

/// `bench ARGS --json`, which must succeed: the report and the stderr.
fn bench_json(args: &[&str]) -> (serde_json::Value, String) {
    let o = bin().args(args).arg("--json").output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(o.status.success(), "{err}");
    (serde_json::from_slice(&o.stdout).expect("valid JSON"), err)
}

#[test]
fn bench_json_has_the_documented_fields_and_matches_the_table() {
    let (r, err) = bench_json(&[
        "bench",
        "--model",
        "DNF",
        "--model",
        "MWF",
        "--instances",
        "256",
        "--instances",
        "1024",
        "--samples",
        "200",
        "--repeat",
        "2",
    ]);
    let readme =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/README.md")).unwrap();
    for top in [
        "tool",
        "version",
        "adapter",
        "cpu_threads",
        "cpu_instances_cap",
        "flops_method",
        "entries",
    ] {
        assert!(r.get(top).is_some(), "no {top}");
        assert!(
            readme.contains(&format!("`{top}`")),
            "README does not document {top}"
        );
    }
    let entries = r["entries"].as_array().unwrap();
    // 2 models x 2 sizes x (GPU f32, GPU f64, CPU): lavapipe offers f64
    assert_eq!(entries.len(), 12, "{entries:?}");
    for e in entries {
        for f in FIELDS {
            assert!(e.get(f).is_some(), "entry without {f}: {e}");
            assert!(
                readme.contains(&format!("`{f}`")),
                "README does not document {f}"
            );
        }
        let rate = e["steps_per_s"].as_f64().unwrap();
        assert!(rate > 0.0, "{e}");
        // the rate is the steps over the fastest repeat
        let steps = e["instance_steps"].as_f64().unwrap();
        let wall = e["wall_s_min"].as_f64().unwrap();
        assert!((rate - steps / wall).abs() <= 1e-9 * rate, "{e}");
        assert!(e["wall_s_min"].as_f64() <= e["wall_s_median"].as_f64());
        if e["backend"] == "gpu" {
            let vs = e["vs_cpu"].as_f64().expect("a GPU entry has its ratio");
            let cpu = entries
                .iter()
                .find(|c| {
                    c["backend"] == "cpu"
                        && c["model"] == e["model"]
                        && c["instances"] == e["instances"]
                })
                .unwrap();
            assert!((vs - rate / cpu["steps_per_s"].as_f64().unwrap()).abs() < 1e-9 * vs);
        } else {
            assert!(e["vs_cpu"].is_null());
            assert!(e["instances_run"].as_u64() <= Some(4096));
        }
        // the table on stderr shows the same measurement
        let line = format!(
            "| {} | {} | {} {} | {} | {} | {} | {} | {:.3} / {:.3} | {:.3e} |",
            e["model"].as_str().unwrap(),
            e["grid"].as_str().unwrap(),
            e["stepping"].as_str().unwrap(),
            e["contact_events"].as_str().unwrap(),
            e["instances"],
            e["samples"],
            e["backend"].as_str().unwrap(),
            e["precision"].as_str().unwrap(),
            wall,
            e["wall_s_median"].as_f64().unwrap(),
            rate
        );
        assert!(err.contains(&line), "table lacks {line}:\n{err}");
    }
}

/// Both contact-event schemes in one run: each located entry's
/// `vs_stepped` is its wall time over the stepped entry of the same backend
/// and precision.
#[test]
fn bench_compares_located_with_stepped_in_one_run() {
    let (r, _) = bench_json(&[
        "bench",
        "--model",
        "MWF",
        "--instances",
        "256",
        "--samples",
        "400",
        "--repeat",
        "1",
        "--precision",
        "f32",
        "--grid",
        "impacting",
        "--contact-events",
        "stepped",
        "--contact-events",
        "located",
    ]);
    let entries = r["entries"].as_array().unwrap();
    // (GPU f32, CPU) x (stepped, located)
    assert_eq!(entries.len(), 4, "{entries:?}");
    for e in entries {
        assert_eq!(e["grid"], "impacting");
        assert_eq!(e["stepping"], "mesh-locked");
        if e["contact_events"] == "stepped" {
            assert!(e["vs_stepped"].is_null(), "{e}");
            continue;
        }
        let base = entries
            .iter()
            .find(|b| {
                b["contact_events"] == "stepped"
                    && b["backend"] == e["backend"]
                    && b["precision"] == e["precision"]
            })
            .expect("the stepped twin");
        let want = e["wall_s_min"].as_f64().unwrap() / base["wall_s_min"].as_f64().unwrap();
        let got = e["vs_stepped"]
            .as_f64()
            .expect("a located entry has its ratio");
        assert!((got - want).abs() <= 1e-9 * want, "{got} vs {want}");
    }
}

#[test]
fn bad_bench_arguments_exit_2() {
    for args in [
        vec!["bench", "--model", "XYZ"],
        vec!["bench", "--precision", "f16"],
        vec!["bench", "--instances", "0"],
    ] {
        let o = bin().args(&args).output().unwrap();
        assert_eq!(
            o.status.code(),
            Some(2),
            "{args:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
}

#[test]
fn gpu_report_script_runs_on_the_software_adapter() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("report");
    let o = Command::new("bash")
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/scripts/gpu-report.sh"
        ))
        .arg(&out)
        .env("GEARLUBE", env!("CARGO_BIN_EXE_gearlube-gpu"))
        // the suite runs tests/reference.rs itself; a cargo test inside a
        // cargo test would wait on the build directory's lock
        .env("GPU_REPORT_SKIP_CARGO", "1")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    for f in [
        "adapter.txt",
        "bench.json",
        "bench.md",
        "check.txt",
        "census.csv",
        "census.manifest.json",
        "summary.txt",
    ] {
        let p = out.join(f);
        assert!(
            p.exists() && std::fs::metadata(&p).unwrap().len() > 0,
            "{f} missing or empty; stderr:\n{err}"
        );
    }
    let adapter = std::fs::read_to_string(out.join("adapter.txt")).unwrap();
    assert!(adapter.contains("llvmpipe"), "{adapter}");
    let b: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("bench.json")).unwrap()).unwrap();
    let entries = b["entries"].as_array().unwrap();
    for n in [1024, 4096, 16384] {
        for m in ["DNF", "MWF"] {
            for p in ["f32", "f64"] {
                assert!(
                    entries.iter().any(|e| e["instances"] == n
                        && e["model"] == m
                        && e["precision"] == p
                        && e["backend"] == "gpu"),
                    "no GPU {m} {p} at {n}"
                );
            }
        }
    }
    let summary = std::fs::read_to_string(out.join("summary.txt")).unwrap();
    for s in [
        "bench: exit 0",
        "check: exit 0",
        "census: exit 0",
        "reference: not run",
    ] {
        assert!(summary.contains(s), "{s:?} not in {summary}");
    }
    let check = std::fs::read_to_string(out.join("check.txt")).unwrap();
    assert!(!check.is_empty());
}
