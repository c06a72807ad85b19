//! Nothing lost, every error clear: kill and resume, shards and merge, a
//! planted unstable instance, and random values for every numeric key.

mod common;
use common::*;
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::{Duration, Instant};

const GRID: &str = "[simulation]\ndiscard = 20000\naverage = 5000\n[grid]\nspeed_rpm = { from = 1000.0, to = 7000.0, count = 16 }\nmodel = [\"DNF\", \"MWF\"]\nviscosity = [0.052, 0.25]\n";

#[test]
fn killed_run_resumes_to_the_same_csv() {
    let d = tempfile::tempdir().unwrap();
    let cfg = write(d.path(), "g.toml", GRID);
    let full = d.path().join("full.csv");
    ok(bin().args(["grid"]).arg(&cfg).arg("-o").arg(&full).args([
        "--backend",
        "gpu",
        "--block",
        "4",
    ]));
    let out = d.path().join("part.csv");
    let ck = d.path().join("part.checkpoint");
    let mut child = bin()
        .args(["grid"])
        .arg(&cfg)
        .arg("-o")
        .arg(&out)
        .args(["--backend", "gpu", "--block", "4"])
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // wait until some but not all of the 64 lanes are checkpointed, then SIGKILL
    let t0 = Instant::now();
    loop {
        let lines = std::fs::read_to_string(&ck)
            .map(|t| t.lines().count())
            .unwrap_or(0);
        if lines > 1 + 8 {
            break;
        }
        assert!(
            child.try_wait().unwrap().is_none(),
            "the run finished before it could be killed; make it longer"
        );
        assert!(
            t0.elapsed() < Duration::from_secs(120),
            "no progress in the checkpoint"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().unwrap(); // SIGKILL on unix
    child.wait().unwrap();
    let kept = std::fs::read_to_string(&ck).unwrap().lines().count() - 1;
    assert!(kept < 64, "all lanes were done before the kill ({kept})");
    assert!(
        !out.exists(),
        "a killed run must not leave a result under the final name"
    );
    let killed_checkpoint = std::fs::read(&ck).unwrap();
    // without --resume the checkpoint is protected
    let o = bin()
        .args(["grid"])
        .arg(&cfg)
        .arg("-o")
        .arg(&out)
        .args(["--backend", "gpu"])
        .output()
        .unwrap();
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("--resume"));
    ok(bin().args(["grid"]).arg(&cfg).arg("-o").arg(&out).args([
        "--backend",
        "gpu",
        "--block",
        "4",
        "--resume",
    ]));
    assert_eq!(
        std::fs::read(&full).unwrap(),
        std::fs::read(&out).unwrap(),
        "resumed CSV differs from the uninterrupted one"
    );
    assert!(
        !ck.exists(),
        "the checkpoint is removed once the result is complete"
    );
    let manifest = |name: &str| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(d.path().join(name)).unwrap()).unwrap()
    };
    let (resumed, whole) = (
        manifest("part.manifest.json"),
        manifest("full.manifest.json"),
    );
    assert_eq!(resumed["resumed"], true);
    // the lanes in the checkpoint were reused, not recomputed: the resumed
    // run integrated only the others (the bytes above match either way)
    let steps = |m: &serde_json::Value| m["instance_steps"].as_u64().unwrap();
    let per_lane = steps(&whole) / 64;
    assert_eq!(
        steps(&resumed),
        steps(&whole) - kept as u64 * per_lane,
        "resumed run: {} instance-steps, full {} for 64 lanes, {kept} lanes were checkpointed",
        steps(&resumed),
        steps(&whole)
    );
    // the checkpoint of one config is refused by another (here: one more
    // speed, so the same lane count would not do either)
    let other = write(
        d.path(),
        "h.toml",
        &GRID.replace("count = 16", "count = 17"),
    );
    std::fs::write(d.path().join("y.checkpoint"), &killed_checkpoint).unwrap();
    let o = bin()
        .args(["grid"])
        .arg(&other)
        .arg("-o")
        .arg(d.path().join("y.csv"))
        .args(["--backend", "cpu", "--resume"])
        .output()
        .unwrap();
    assert!(
        !o.status.success() && String::from_utf8_lossy(&o.stderr).contains("different config"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// Ctrl-C (SIGINT) and SIGTERM (Slurm's preemption, time limit, scancel,
/// requeue): the run stops after the current chunk, says so, keeps what it
/// finished, exits with 128 + the signal (130, 143: the README), and
/// --resume completes it to the same bytes as a run never interrupted.
#[test]
fn interrupt_stops_cleanly_and_resumes() {
    interrupted_by("INT", 130);
}

#[test]
fn sigterm_stops_cleanly_and_resumes() {
    interrupted_by("TERM", 143);
}

fn interrupted_by(signal: &str, status: i32) {
    let d = tempfile::tempdir().unwrap();
    // ~1 s on the CPU, so that the interrupt lands well inside the run
    let cfg = write(
        d.path(),
        "g.toml",
        &GRID.replace("discard = 20000", "discard = 100000"),
    );
    let r = interrupt_and_resume(d.path(), "grid", &cfg, 4, signal, |o, kept| {
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(status), "{err}");
        assert!(
            err.contains(&format!("interrupted by SIG{signal}")) && err.contains("--resume"),
            "{err}"
        );
        assert!(
            !d.path().join("part.csv").exists(),
            "no result under the final name after an interrupt"
        );
        assert!((4..64).contains(&kept), "{kept} lanes kept");
    });
    assert_eq!(
        std::fs::read(&r.full).unwrap(),
        std::fs::read(&r.part).unwrap()
    );
    // and the kept lanes were reused: the resumed run integrated the rest only
    assert_eq!(
        r.resumed_steps,
        r.whole_steps - r.kept as u64 * (r.whole_steps / 64),
        "{} of {} steps redone",
        r.resumed_steps,
        r.whole_steps
    );
}

#[test]
fn three_shards_merge_into_the_single_run() {
    let d = tempfile::tempdir().unwrap();
    let cfg = write(d.path(), "g.toml", GRID);
    let full = d.path().join("full.csv");
    ok(bin()
        .args(["grid"])
        .arg(&cfg)
        .arg("-o")
        .arg(&full)
        .args(["--backend", "gpu"]));
    let shard = |i: usize| d.path().join(format!("s{i}.csv"));
    for i in 1..=3 {
        ok(bin()
            .args(["grid"])
            .arg(&cfg)
            .arg("-o")
            .arg(shard(i))
            .args(["--backend", "gpu", "--shard", &format!("{i}/3")]));
    }
    let merged = d.path().join("merged.csv");
    ok(bin()
        .arg("merge")
        .arg(shard(2))
        .arg(shard(3))
        .arg(shard(1))
        .arg("-o")
        .arg(&merged));
    assert_eq!(
        std::fs::read(&full).unwrap(),
        std::fs::read(&merged).unwrap()
    );

    let fails = |args: &[PathBuf], needle: &str| {
        let out = d.path().join("bad.csv");
        let o = bin()
            .arg("merge")
            .args(args)
            .arg("-o")
            .arg(&out)
            .arg("--force")
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr).to_string();
        // bad input, as a bad config: exit 2 (README), nothing written
        assert_eq!(o.status.code(), Some(2), "merge of {args:?}: {err}");
        assert!(err.contains(needle), "expected {needle:?} in: {err}");
        assert!(!out.exists(), "merge of {args:?} wrote {}", out.display());
    };
    fails(&[shard(1), shard(2)], "shard 3 of 3 missing");
    fails(
        &[shard(1), shard(2), shard(2)],
        "s2.csv are both shard 2 of 3",
    );
    // a shard of another config
    let other = write(
        d.path(),
        "o.toml",
        &GRID.replace("average = 5000", "average = 4000"),
    );
    ok(bin()
        .args(["grid"])
        .arg(&other)
        .arg("-o")
        .arg(d.path().join("o3.csv"))
        .args(["--backend", "cpu", "--shard", "3/3"]));
    fails(
        &[shard(1), shard(2), d.path().join("o3.csv")],
        "o3.csv comes from a different config",
    );
    // a truncated shard
    let text = std::fs::read_to_string(shard(2)).unwrap();
    let cut: String = text.lines().take(3).map(|l| format!("{l}\n")).collect();
    std::fs::write(shard(2), cut).unwrap();
    fails(&[shard(1), shard(2), shard(3)], "s2.csv is incomplete");
}

#[test]
fn an_unstable_instance_is_flagged_and_harms_no_other() {
    let d = tempfile::tempdir().unwrap();
    // contact stepped: located, the film's near zone is taken in sub-legs
    // short against the gap, and there the 1e4 Pa s film no longer breaks
    // RK4 (the instance then ends period-1, the flanks held apart)
    let base = "model = \"MNF\"\n[simulation]\ndiscard = 4000\naverage = 2000\nsubsteps = 1\ncontact_events = \"stepped\"\n[grid]\nspeed_rpm = [1613.0, 4217.0]\n";
    let with = write(
        d.path(),
        "with.toml",
        &format!("{base}viscosity = [0.052, 1e4, 0.25]\n"),
    );
    let without = write(
        d.path(),
        "without.toml",
        &format!("{base}viscosity = [0.052, 0.25]\n"),
    );
    for backend in ["gpu", "cpu"] {
        let a = d.path().join(format!("with_{backend}.csv"));
        let b = d.path().join(format!("without_{backend}.csv"));
        let err = ok(bin()
            .args(["grid"])
            .arg(&with)
            .arg("-o")
            .arg(&a)
            .args(["--backend", backend]));
        assert!(
            err.contains("unstable"),
            "an explicit substeps that breaks the bound is a warning: {err}"
        );
        ok(bin()
            .args(["grid"])
            .arg(&without)
            .arg("-o")
            .arg(&b)
            .args(["--backend", backend]));
        let rows = |p: &Path| -> Vec<csv::StringRecord> {
            csv::Reader::from_path(p)
                .unwrap()
                .records()
                .map(|r| r.unwrap())
                .collect()
        };
        let (ra, rb) = (rows(&a), rows(&b));
        let h: Vec<String> = csv::Reader::from_path(&a)
            .unwrap()
            .headers()
            .unwrap()
            .iter()
            .map(String::from)
            .collect();
        let col = |n: &str| h.iter().position(|x| x == n).unwrap();
        let diverged: Vec<_> = ra.iter().filter(|r| &r[2] == "10000").collect();
        assert_eq!(diverged.len(), 2);
        for r in &diverged {
            assert_eq!(&r[col("status")], "diverged", "{r:?}");
            assert!(
                r[col("diverged_sample")].parse::<u32>().unwrap() > 0,
                "the sample where it diverged: {r:?}"
            );
        }
        let stable: Vec<_> = ra.iter().filter(|r| &r[2] != "10000").collect();
        assert_eq!(stable.len(), rb.len());
        for (x, y) in stable.iter().zip(&rb) {
            assert_eq!(
                *x, y,
                "a stable instance changed because an unstable one ran beside it"
            );
        }
    }
}

mod random_values {
    use gearlube_gpu::config::{PARAMS, parse_str};
    use proptest::prelude::*;

    fn value() -> impl Strategy<Value = String> {
        prop_oneof![
            any::<f64>().prop_map(|x| if x.is_finite() {
                format!("{x:e}")
            } else if x.is_nan() {
                "nan".into()
            } else if x > 0.0 {
                "inf".into()
            } else {
                "-inf".into()
            }),
            any::<i64>().prop_map(|i| i.to_string()),
            (-1e3f64..1e3).prop_map(|x| format!("{x}")),
            Just("\"text\"".to_string()),
            Just("[]".to_string()),
            Just("true".to_string()),
            (0.0f64..1e-3).prop_map(|x| format!("[{x}, {}]", x * 2.0)),
            Just("{ from = 5.0, to = 1.0, count = 2 }".to_string()),
            Just("{ from = 1.0, to = 1e9, ratio = 1.0000001 }".to_string()),
        ]
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 256, .. ProptestConfig::default() })]
        #[test]
        fn any_value_of_any_numeric_key_gives_ok_or_a_config_error(i in 0usize..(PARAMS.len() + 5), v in value(), as_axis in any::<bool>()) {
            let sim = ["dt", "discard", "average", "substeps", "chunk_samples"];
            let text = if i < PARAMS.len() {
                let s = &PARAMS[i];
                if as_axis { format!("[grid]\nspeed_rpm = [1000.0]\n{} = {v}\n", s.key) } else { format!("[{}]\n{} = {v}\n[grid]\nspeed_rpm = [1000.0]\n", s.table, s.key) }
            } else if as_axis {
                format!("[grid]\nspeed_rpm = {v}\n")
            } else {
                format!("[simulation]\n{} = {v}\n[grid]\nspeed_rpm = [1000.0]\n", sim[i - PARAMS.len()])
            };
            let r = std::panic::catch_unwind(|| {
                parse_str(&text, "random.toml").and_then(|c| gearlube_gpu::schedule::grid_lanes(&c).map(|l| l.len()))
            });
            prop_assert!(r.is_ok(), "panicked on {text:?}");
            if let Ok(Err(e)) = r {
                prop_assert!(e.to_string().starts_with("random.toml"), "{e}");
                // what the CLI exits with for it: 2, an invalid config
                let f = gearlube_gpu::cli::Failure::from(e);
                prop_assert_eq!(f.exit_code(), 2);
            }
        }
    }
}

/// A plain grid streams its rows block by block (report::stream); with
/// `--poincare` the rows are collected and written at the end. Both give
/// the same rows CSV, on both backends, in several blocks and in one, and
/// the streamed run leaves no temporary file.
#[test]
fn streamed_rows_are_the_collected_rows() {
    let d = tempfile::tempdir().unwrap();
    let cfg = write(
        d.path(),
        "g.toml",
        &GRID.replace("discard = 20000", "discard = 4000"),
    );
    for backend in ["gpu", "cpu"] {
        for block in ["5", "8192"] {
            let s = d.path().join(format!("s_{backend}_{block}.csv"));
            let c = d.path().join(format!("c_{backend}_{block}.csv"));
            ok(bin().args(["grid"]).arg(&cfg).arg("-o").arg(&s).args([
                "--backend",
                backend,
                "--block",
                block,
            ]));
            ok(bin().args(["grid"]).arg(&cfg).arg("-o").arg(&c).args([
                "--backend",
                backend,
                "--block",
                block,
                "--poincare",
            ]));
            assert_eq!(
                std::fs::read(&s).unwrap(),
                std::fs::read(&c).unwrap(),
                "{backend}, blocks of {block}: streamed rows differ"
            );
            let left: Vec<_> = std::fs::read_dir(d.path())
                .unwrap()
                .filter_map(|e| e.ok())
                .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
                .collect();
            assert!(left.is_empty(), "temporary files left: {left:?}");
        }
    }
}

/// `grid CONFIG -o OUT ARGS`, stopped by SIGTERM once its checkpoint holds
/// `lanes` finished lanes: the checkpoint's bytes.
fn stopped_checkpoint(cfg: &Path, out: &Path, args: &[&str], lanes: usize) -> Vec<u8> {
    let ck = out.with_extension("checkpoint");
    let mut child = bin()
        .args(["grid"])
        .arg(cfg)
        .arg("-o")
        .arg(out)
        .args(args)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while std::fs::read_to_string(&ck)
        .map(|t| t.lines().count())
        .unwrap_or(0)
        < 1 + lanes
    {
        assert!(t0.elapsed() < Duration::from_secs(120), "no progress");
        assert!(
            child.try_wait().unwrap().is_none(),
            "the run finished before it could be stopped; make it longer"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    let st = std::process::Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(st.success());
    let o = child.wait_with_output().unwrap();
    assert_eq!(
        o.status.code(),
        Some(143),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    std::fs::read(&ck).unwrap()
}

/// A checkpoint knows the run that wrote it: its shard, its backend and the
/// precision of its rows, beside the config. `--resume` by another shard
/// (whose lanes are other operating points: shard 1's rows would be
/// written under shard 2's parameters), another backend or precision (rows
/// of two computations in one file) is refused as a command line that does
/// not fit (exit 2, naming what differs), the checkpoint left as it was;
/// the right one resumes.
#[test]
fn a_checkpoint_is_resumed_only_by_the_run_that_wrote_it() {
    let d = tempfile::tempdir().unwrap();
    let text = GRID.replace("discard = 20000", "discard = 100000");
    let cfg = write(d.path(), "g.toml", &text);
    let f64_cfg = write(
        d.path(),
        "g64.toml",
        &text.replace("[simulation]\n", "[simulation]\nprecision = \"f64\"\n"),
    );
    let refused = |cfg: &Path, out: &Path, args: &[&str], ck: &[u8], needles: &[&str]| {
        let o = bin()
            .args(["grid"])
            .arg(cfg)
            .arg("-o")
            .arg(out)
            .args(args)
            .arg("--resume")
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "--resume {args:?}: {err}");
        for n in needles {
            assert!(err.contains(n), "--resume {args:?}: {n:?} not in {err}");
        }
        assert!(!out.exists(), "--resume {args:?} wrote a result");
        assert_eq!(
            std::fs::read(out.with_extension("checkpoint")).unwrap(),
            ck,
            "--resume {args:?} changed the checkpoint it refused"
        );
    };
    for (backend, other) in [("cpu", "gpu"), ("gpu", "cpu")] {
        let out = d.path().join(format!("{backend}.csv"));
        let block = ["--backend", backend, "--block", "4"];
        let ck = stopped_checkpoint(&cfg, &out, &[&block[..], &["--shard", "1/2"]].concat(), 4);
        refused(
            &cfg,
            &out,
            &[&block[..], &["--shard", "2/2"]].concat(),
            &ck,
            &["was written by --shard 1/2", "this run is --shard 2/2"],
        );
        refused(
            &cfg,
            &out,
            &block,
            &ck,
            &["was written by --shard 1/2", "this run is without --shard"],
        );
        refused(
            &cfg,
            &out,
            &["--backend", other, "--block", "4", "--shard", "1/2"],
            &ck,
            &[
                &format!("was written on the {backend} backend"),
                &format!("this run is on the {other}"),
            ],
        );
        if backend == "gpu" {
            refused(
                &f64_cfg,
                &out,
                &[&block[..], &["--shard", "1/2"]].concat(),
                &ck,
                &["was written in f32", "this run computes in f64"],
            );
        }
        // the run that wrote it resumes, to the bytes of its shard run whole
        let whole = d.path().join(format!("{backend}-whole.csv"));
        ok(bin()
            .args(["grid"])
            .arg(&cfg)
            .arg("-o")
            .arg(&whole)
            .args(block)
            .args(["--shard", "1/2"]));
        ok(bin()
            .args(["grid"])
            .arg(&cfg)
            .arg("-o")
            .arg(&out)
            .args(block)
            .args(["--shard", "1/2", "--resume"]));
        assert_eq!(
            std::fs::read(&whole).unwrap(),
            std::fs::read(&out).unwrap(),
            "{backend}: the resumed shard differs from the shard run whole"
        );
    }
}

/// `--resume` rewrites the checkpoint without its torn tail. A kill while
/// it does (here the file-size limit's SIGXFSZ, halfway through the
/// rewrite) must leave the checkpoint as it was: every lane it held is
/// still there and the run resumes to the uninterrupted bytes.
#[test]
fn a_kill_while_the_checkpoint_is_rewritten_loses_nothing() {
    let d = tempfile::tempdir().unwrap();
    let cfg = write(
        d.path(),
        "g.toml",
        &GRID.replace("discard = 20000", "discard = 400000"),
    );
    let full = d.path().join("full.csv");
    let args = ["--backend", "cpu", "--block", "4"];
    ok(bin()
        .args(["grid"])
        .arg(&cfg)
        .arg("-o")
        .arg(&full)
        .args(args));
    let out = d.path().join("part.csv");
    let ck_path = d.path().join("part.checkpoint");
    let ck = stopped_checkpoint(&cfg, &out, &args, 16);
    let lanes = |b: &[u8]| String::from_utf8_lossy(b).lines().count().saturating_sub(1);
    let held = lanes(&ck);
    // a limit below the checkpoint's size: the rewrite is killed once it
    // has written that much (bash's ulimit -f counts 1024-byte blocks)
    let limit_kb = (ck.len() / 2 / 1024).max(1);
    assert!(ck.len() >= 4096, "a checkpoint of {} bytes", ck.len());
    let mut c = std::process::Command::new("bash");
    c.arg("-c")
        .arg(format!("ulimit -f {limit_kb}; exec \"$0\" \"$@\""))
        .arg(env!("CARGO_BIN_EXE_gearlube-gpu"))
        .arg("grid")
        .arg(&cfg)
        .arg("-o")
        .arg(&out)
        .args(args)
        .arg("--resume");
    test_env(&mut c);
    let o = c.output().unwrap();
    assert!(
        !o.status.success(),
        "the resume was meant to be killed by the size limit: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let after = std::fs::read(&ck_path).unwrap_or_default();
    assert_eq!(
        lanes(&after).min(held),
        held,
        "a kill during the rewrite lost lanes: the checkpoint held {held}, {} after ({} of {} bytes)",
        lanes(&after),
        after.len(),
        ck.len()
    );
    assert_eq!(after, ck, "the checkpoint changed under a killed rewrite");
    ok(bin()
        .args(["grid"])
        .arg(&cfg)
        .arg("-o")
        .arg(&out)
        .args(args)
        .arg("--resume"));
    assert_eq!(
        std::fs::read(&full).unwrap(),
        std::fs::read(&out).unwrap(),
        "resumed CSV differs from the uninterrupted one"
    );
}
