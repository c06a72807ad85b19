//! The in-memory tables of `api` (what the Python package's DataFrames are
//! made of) hold what the CLI writes: a plain grid's columns, built block
//! by block while the run goes, equal the CSV that `csv_out` renders of the
//! same rows read back with the Layout's types; the job without an output
//! leaves no file behind.

mod common;

use gearlube_gpu::api::{self, Run};
use gearlube_gpu::engine::Backend;
use gearlube_gpu::job::Hooks;
use gearlube_gpu::knobs::Knobs;
use gearlube_gpu::report::frame::{Frame, Values};

const CONFIG: &str = r#"
model = "MWF"
[simulation]
discard = 6000
average = 2000
[grid]
model = ["DNF", "MWF"]
speed_rpm = [1217.0, 3011.0, 4507.0]
viscosity = [0.052, 0.25]
[diagnostics]
poincare_points = 16
lyapunov = true
"#;

fn run(backend: Backend, knobs: &Knobs) -> Run<'_> {
    Run {
        backend,
        adapter: None,
        knobs,
        hooks: Hooks {
            progress: &|_, _| {},
            stop: &|| false,
            warn: &|_| {},
        },
    }
}

/// The CLI's `command` on the CPU path for the config `text`: its rows CSV.
fn cli_cpu(dir: &std::path::Path, command: &str, text: &str) -> std::path::PathBuf {
    let path = common::write(dir, &format!("{command}.toml"), text);
    let out = dir.join(format!("{command}.csv"));
    common::ok(common::bin().args([
        command,
        path.to_str().unwrap(),
        "--backend",
        "cpu",
        "-o",
        out.to_str().unwrap(),
    ]));
    out
}

/// The frame equals the CSV at `path` read back with `layout`'s types.
fn same(frame: &Frame, path: &std::path::Path, layout: &gearlube_gpu::report::csv_out::Layout) {
    let bytes = std::fs::read(path).unwrap();
    let back = Frame::from_layout_csv(&bytes, layout).unwrap();
    let names = |f: &Frame| f.columns.iter().map(|c| c.0.clone()).collect::<Vec<_>>();
    assert_eq!(names(frame), names(&back));
    assert_eq!(frame.rows(), back.rows());
    for ((name, a), (_, b)) in frame.columns.iter().zip(&back.columns) {
        match (a, b) {
            (Values::F64(a), Values::F64(b)) => {
                for (x, y) in a.iter().zip(b) {
                    assert!(x == y || (x.is_nan() && y.is_nan()), "{name}: {x} != {y}");
                }
            }
            (
                Values::Text {
                    codes: ca,
                    categories: ka,
                    ..
                },
                Values::Text {
                    codes: cb,
                    categories: kb,
                    ..
                },
            ) => {
                let text = |c: &[i32], k: &[String]| -> Vec<Option<String>> {
                    c.iter()
                        .map(|&i| (i >= 0).then(|| k[i as usize].clone()))
                        .collect()
                };
                assert_eq!(text(ca, ka), text(cb, kb), "{name}");
            }
            (a, b) => assert_eq!(a, b, "{name}"),
        }
    }
}

#[test]
fn a_sweep_frame_is_the_cli_csv_as_values() {
    let text = format!(
        "{CONFIG}\n[sweep]\nspeed_rpm = {{ from = 2500.0, to = 5000.0, ratio = 1.1 }}\nviscosity = [0.052, 0.25]\n"
    );
    let knobs = Knobs::default();
    let mut cfg = api::config_from_toml(&text, "sweep.toml").unwrap();
    let (t, jumps) = api::sweep(&mut cfg, &run(Backend::Cpu, &knobs)).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let out = cli_cpu(dir.path(), "sweep", &text);
    let diag = cfg.sim.diag.clone();
    let layout = gearlube_gpu::report::csv_out::Layout::new(&[], true, &diag, false);
    // 2 viscosities x 2 directions x 8 speeds: each lane's speeds in order
    assert_eq!(t.frame.rows(), 32);
    same(&t.frame, &out, &layout);
    let j = std::fs::read(dir.path().join("sweep_jumps.csv")).unwrap();
    assert_eq!(jumps, Frame::from_plain_csv(&j).unwrap());
    assert_eq!(jumps.rows(), 2);
}

#[test]
fn a_grid_frame_is_the_cli_csv_as_values() {
    let knobs = Knobs::default();
    let mut cfg = api::config_from_toml(CONFIG, "frame.toml").unwrap();
    let t = api::grid(&mut cfg, false, &run(Backend::Cpu, &knobs)).unwrap();
    assert_eq!(t.frame.rows(), 12);
    // the same config through the CLI, read back into a frame
    let dir = tempfile::tempdir().unwrap();
    let out = cli_cpu(dir.path(), "grid", CONFIG);
    let diag = cfg.sim.diag.clone();
    let layout = gearlube_gpu::report::csv_out::Layout::new(&[], false, &diag, false);
    same(&t.frame, &out, &layout);
    assert_eq!(t.manifest["output"], "(in memory)");
    assert_eq!(t.manifest["rows"], 12);
    // nothing was written beside the working directory's files
    assert!(!std::path::Path::new("(in memory)").exists());
}

#[test]
fn f32_columns_read_back_as_the_computed_values() {
    // the shortest text of an f32 parsed as f32 is that f32: a GPU table
    // read from its CSV is the table
    let csv = b"rdte,period,model\n1.2345678e-4,3,DNF\n3.4028235e38,,MWF\nNaN,1,DNF\n";
    let f = Frame::from_csv(
        csv,
        &|n| match n {
            "rdte" => Some(gearlube_gpu::report::columns::Kind::Real),
            "period" => Some(gearlube_gpu::report::columns::Kind::OptInt32),
            _ => None,
        },
        true,
    )
    .unwrap();
    match f.column("rdte").unwrap() {
        Values::F32(v) => {
            assert_eq!(v[0], 1.2345678e-4f32);
            assert_eq!(v[1], f32::MAX);
            assert!(v[2].is_nan());
        }
        v => panic!("{v:?}"),
    }
    assert_eq!(
        f.column("period").unwrap(),
        &Values::I32 {
            values: vec![3, 0, 1],
            valid: vec![true, false, true]
        }
    );
    match f.column("model").unwrap() {
        Values::Text {
            codes, categories, ..
        } => {
            assert_eq!(codes, &[0, 1, 0]);
            assert_eq!(categories, &["DNF", "MWF"]);
        }
        v => panic!("{v:?}"),
    }
}

#[test]
fn a_stopped_job_without_an_output_is_interrupted_and_writes_nothing() {
    let knobs = Knobs::default();
    let mut cfg = api::config_from_toml(CONFIG, "frame.toml").unwrap();
    let r = Run {
        hooks: Hooks {
            progress: &|_, _| {},
            stop: &|| true,
            warn: &|_| {},
        },
        ..run(Backend::Cpu, &knobs)
    };
    let e = api::grid(&mut cfg, false, &r).err().expect("stopped");
    match e {
        gearlube_gpu::session::Failure::Run(e) => assert!(
            e.downcast_ref::<gearlube_gpu::stop::Interrupted>()
                .is_some(),
            "{e:#}"
        ),
        f => panic!("{f}"),
    }
}

#[test]
fn a_dict_config_is_the_toml_config() {
    let json = r#"{"model": "MWF", "simulation": {"discard": 6000, "average": 2000},
        "grid": {"speed_rpm": [3011.0, 1217.0], "model": ["DNF", "MWF"], "viscosity": [0.052, 0.25]},
        "diagnostics": {"poincare_points": 16, "lyapunov": true}}"#;
    let a = api::config_from_json(json, "<dict>").unwrap();
    let b = api::config_from_toml(CONFIG, "x").unwrap();
    assert_eq!(a.sim.discard, b.sim.discard);
    // axes keep the speed first, whatever order a dict gives
    let keys = |c: &gearlube_gpu::config::Config| {
        c.grid
            .as_ref()
            .unwrap()
            .iter()
            .map(|a| a.key.name().to_string())
            .collect::<Vec<_>>()
    };
    assert_eq!(keys(&a), keys(&b));
    let e = api::config_from_json(r#"{"model": null}"#, "<dict>")
        .err()
        .unwrap();
    assert!(e.message.starts_with("not a config"), "{e}");
}

/// A command asks the run for what it needs (a census: the orbits) and
/// leaves the user's config as loaded (before, `api::grid` set
/// `keep_orbit` on it, and a program reusing the object carried it into
/// its next run); the census's manifest records the settings its run
/// used.
#[test]
fn a_command_leaves_the_config_as_loaded() {
    let knobs = Knobs::default();
    let text = format!("{CONFIG}[starts]\ncount = 2\nseed = 1\n");
    let mut cfg = api::config_from_toml(&text, "census.toml").unwrap();
    let loaded = format!("{:?}", cfg.sim);
    let t = api::grid(&mut cfg, false, &run(Backend::Cpu, &knobs)).unwrap();
    assert_eq!(
        format!("{:?}", cfg.sim),
        loaded,
        "the census changed the config"
    );
    assert!(!cfg.sim.keep_orbit && !cfg.sim.keep_sections);
    assert_eq!(t.manifest["resolved"]["simulation"]["keep_orbit"], true);
}

/// `api::branches`' progress (the Python package's bar) counts a thousand
/// per family whose branches are all followed and a thousand more for the
/// stable points' windows, which run after the last family: before, it
/// counted families only and read full through the windows, most of a CPU
/// run's time.
#[test]
fn branches_progress_reads_full_only_after_the_windows() {
    let knobs = Knobs::default();
    let text = "model = \"DNF\"\n[simulation]\ndiscard = 20000\naverage = 4000\nsubsteps = 4\n\
                contact_profile = \"fourier30\"\nstepping = \"mesh-locked\"\ncontact_events = \"located\"\n\
                precision = \"f64\"\n[branches]\nspeed_rpm = { from = 1900.0, to = 2050.0 }\n";
    let mut cfg = api::config_from_toml(text, "branches.toml").unwrap();
    let seen = std::sync::Mutex::new(vec![]);
    let r = Run {
        backend: Backend::Cpu,
        adapter: None,
        knobs: &knobs,
        hooks: Hooks {
            progress: &|d, t| seen.lock().unwrap().push((d, t)),
            stop: &|| false,
            warn: &|_| {},
        },
    };
    api::branches(&mut cfg, &r).unwrap();
    let seen = seen.into_inner().unwrap();
    assert!(seen.iter().all(|&(_, t)| t == 2000), "{seen:?}");
    assert!(seen.windows(2).all(|w| w[0].0 <= w[1].0), "{seen:?}");
    let first_window = seen.iter().position(|&(d, _)| d > 1000);
    let family_done = seen.iter().position(|&(d, _)| d == 1000);
    assert!(
        family_done.is_some() && family_done < first_window,
        "{seen:?}"
    );
    assert!(seen.iter().any(|&(d, _)| d > 1000 && d < 2000), "{seen:?}");
    assert_eq!(seen.last(), Some(&(2000, 2000)));
}
