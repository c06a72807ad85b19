//! Every command that runs stops on SIGINT (Ctrl-C) and SIGTERM (a
//! scheduler's preemption) after its chunk in flight, says so and exits
//! with 128 + the signal (130, 143: the README), even when it was started
//! the way a script starts a job with `&`: SIGINT and SIGQUIT ignored
//! (inherited from the shell) and no terminal. A run the signal does not
//! stop is ended by the test after a few seconds, so a failure costs
//! seconds, not the run.

mod common;
use common::*;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// How long a run may go on after the signal: its chunk in flight (a
/// dispatch, a CPU lane of these configs, 4096 samples of a trace) is well
/// under this.
const STOP_WITHIN: Duration = Duration::from_secs(20);

const SIGINT: i32 = 2;
const SIGTERM: i32 = 15;

/// The CLI started as `cmd &` in a script starts it: SIGINT and SIGQUIT
/// ignored, stdin from /dev/null (bash's `trap ''` is inherited across
/// exec, as the shell's own ignore is).
fn background(args: &[&str]) -> Child {
    let mut c = Command::new("bash");
    c.arg("-c")
        .arg(r#"trap '' INT QUIT; exec "$0" "$@""#)
        .arg(env!("CARGO_BIN_EXE_gearlube-gpu"))
        .args(args);
    test_env(&mut c);
    c.stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// The signal set a process catches, from /proc (bit s-1 for signal s).
fn caught(pid: u32) -> u64 {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("SigCgt:"))
                .and_then(|h| u64::from_str_radix(h.trim(), 16).ok())
        })
        .unwrap_or(0)
}

/// Sends `sig` once the CLI (not the shell before its exec) catches it, or
/// after 5 s when it never does; waits at most `STOP_WITHIN` for it to end
/// (then kills it); its exit code, stderr, and the seconds it took after
/// the signal.
fn stop_with(mut child: Child, sig: i32) -> (Option<i32>, String, f64) {
    let pid = child.id();
    let exe = std::fs::canonicalize(env!("CARGO_BIN_EXE_gearlube-gpu")).unwrap();
    let t0 = Instant::now();
    while !(std::fs::read_link(format!("/proc/{pid}/exe")).ok() == Some(exe.clone())
        && caught(pid) & (1 << (sig - 1)) != 0)
    {
        if t0.elapsed() > Duration::from_secs(5) {
            break;
        }
        assert!(
            child.try_wait().unwrap().is_none(),
            "the run ended before the signal; make it longer"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    // inside the run, not at its start
    std::thread::sleep(Duration::from_millis(700));
    assert!(
        child.try_wait().unwrap().is_none(),
        "the run ended before the signal; make it longer"
    );
    let st = Command::new("kill")
        .args([&format!("-{sig}"), &pid.to_string()])
        .status()
        .unwrap();
    assert!(st.success());
    let t1 = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if t1.elapsed() > STOP_WITHIN {
            child.kill().ok();
            child.wait().ok();
            panic!(
                "signal {sig} did not stop the run: still running {} s after it (killed)",
                STOP_WITHIN.as_secs()
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let took = t1.elapsed().as_secs_f64();
    let mut err = String::new();
    use std::io::Read;
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut err)
        .unwrap();
    use std::os::unix::process::ExitStatusExt;
    assert!(
        status.signal().is_none(),
        "the run was killed by signal {:?}, where it should stop and exit {}: {err}",
        status.signal(),
        128 + sig
    );
    (status.code(), err, took)
}

/// `args` (the command, then its options after the config) stopped by
/// SIGINT, then again by SIGTERM, each started as a background job.
fn stops(args: &[&str], config_text: &str) {
    let d = tempfile::tempdir().unwrap();
    let cfg = write(d.path(), "long.toml", config_text);
    let cfg = cfg.to_str().unwrap();
    for (sig, name) in [(SIGINT, "SIGINT"), (SIGTERM, "SIGTERM")] {
        let out = d.path().join(format!("out-{name}.csv"));
        let o = out.to_str().unwrap().to_string();
        let mut a = vec![args[0], cfg];
        a.extend(&args[1..]);
        if args[0] != "check" {
            a.extend(["-o", &o]);
        }
        let (code, err, took) = stop_with(background(&a), sig);
        assert_eq!(code, Some(128 + sig), "{args:?} after {name}: {err}");
        assert!(
            err.contains(&format!("interrupted by {name}")),
            "{args:?} after {name}: {err}"
        );
        assert!(!out.exists(), "{args:?}: a stopped run wrote {o}");
        eprintln!("{args:?}: stopped {took:.2} s after {name}");
    }
}

/// A window far longer than a test: only the stop ends it in seconds.
const LONG: &str = "model = \"MWF\"\n[simulation]\ndiscard = 200000000\naverage = 2000\n";

#[test]
fn trace_stops_on_a_signal() {
    stops(&["trace", "--speed", "3011"], LONG);
}

#[test]
fn orbit_stops_on_a_signal_on_the_gpu() {
    stops(&["orbit", "--speed", "3011", "--backend", "gpu"], LONG);
}

#[test]
fn orbit_stops_on_a_signal_on_the_cpu() {
    // the CPU path's chunk is a lane: a window of a second or two, which
    // the stop waits for
    stops(
        &["orbit", "--speed", "3011", "--backend", "cpu"],
        &LONG.replace("200000000", "30000000"),
    );
}

#[test]
fn check_stops_on_a_signal() {
    stops(
        &["check", "--samples", "1"],
        &format!("{LONG}[grid]\nspeed_rpm = [3011.0]\n"),
    );
}

#[test]
fn bench_stops_on_a_signal() {
    for backend in ["cpu", "gpu"] {
        for (sig, name) in [(SIGINT, "SIGINT"), (SIGTERM, "SIGTERM")] {
            let child = background(&[
                "bench",
                "--model",
                "DNF",
                "--instances",
                "64",
                "--samples",
                "4000000",
                "--precision",
                "f32",
                "--repeat",
                "1",
                "--backend",
                backend,
            ]);
            let (code, err, took) = stop_with(child, sig);
            assert_eq!(code, Some(128 + sig), "bench {backend} after {name}: {err}");
            assert!(
                err.contains(&format!("interrupted by {name}")),
                "bench {backend} after {name}: {err}"
            );
            eprintln!("bench {backend}: stopped {took:.2} s after {name}");
        }
    }
}

#[test]
fn grid_sweep_and_basins_stop_on_a_signal() {
    let grid = format!("{LONG}[grid]\nspeed_rpm = [2011.0, 3011.0, 4507.0]\n");
    stops(&["grid", "--backend", "gpu"], &grid);
    // the CPU path stops between lanes: many lanes of a second or so
    stops(
        &["grid", "--backend", "cpu", "--block", "1"],
        &format!(
            "{}[grid]\nspeed_rpm = {{ from = 1500.0, to = 7000.0, count = 64 }}\n",
            LONG.replace("200000000", "2000000")
        ),
    );
    stops(
        &["sweep", "--backend", "gpu"],
        &format!("{LONG}[sweep]\nspeed_rpm = {{ from = 2000.0, to = 3000.0, ratio = 1.1 }}\n"),
    );
    stops(
        &[
            "basins",
            "--speed",
            "3011",
            "--resolution",
            "4",
            "--backend",
            "gpu",
        ],
        LONG,
    );
}

#[test]
fn branches_stops_on_a_signal() {
    // the starts' window is the long one; the stop keeps the checkpoint
    let cfg = format!(
        "{}stepping = \"mesh-locked\"\nprecision = \"f64\"\n[branches]\nspeed_rpm = {{ from = 2000.0, to = 3000.0 }}\n",
        LONG.replace("200000000", "30000000")
    );
    stops(&["branches", "--backend", "cpu"], &cfg);
    stops(
        &["branches", "--backend", "gpu"],
        &cfg.replace("30000000", "200000000"),
    );
}
