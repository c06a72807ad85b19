//! The in-memory tables of `api` (what the Python package's DataFrames are
//! made of) hold what the CLI writes: a plain grid's columns, built block
//! by block while the run goes, write the very CSV that `csv_out` renders
//! of the same rows; the job without an output leaves no file behind.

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

/// The frame's CSV is the CLI's file at `path`, byte for byte: the frame
/// holds each cell the file says (every real's text is the shortest that
/// reads back to its value).
fn same(frame: &Frame, path: &std::path::Path) {
    let bytes = std::fs::read_to_string(path).unwrap();
    assert_eq!(frame.csv(), bytes);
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
    // 2 viscosities x 2 directions x 8 speeds: each lane's speeds in order
    assert_eq!(t.frame.rows(), 32);
    same(&t.frame, &out);
    same(&jumps, &dir.path().join("sweep_jumps.csv"));
    assert_eq!(jumps.rows(), 2);
    assert!(matches!(jumps.column("up_lane"), Some(Values::I64 { .. })));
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
    same(&t.frame, &out);
    assert_eq!(t.manifest["output"], "(in memory)");
    assert_eq!(t.manifest["rows"], 12);
    // nothing was written beside the working directory's files
    assert!(!std::path::Path::new("(in memory)").exists());
}

/// A GPU f32 run's table holds its reals as the f32 they were computed
/// in (the Parquet file's types), and writes them as their shortest f32
/// text, the CLI's.
#[test]
fn f32_columns_hold_the_computed_values() {
    use gearlube_gpu::report::columns::Cell;
    use gearlube_gpu::report::frame::ColumnKind;
    let cfg = api::config_from_toml(CONFIG, "frame.toml").unwrap();
    let layout = gearlube_gpu::report::csv_out::Layout::new(&[], false, &cfg.sim.diag, true);
    let f = Frame::for_layout(&layout);
    assert!(
        matches!(f.column("rdte"), Some(Values::F32(_))),
        "{:?}",
        f.column("rdte")
    );
    assert_eq!(f.kind("rdte"), Some(ColumnKind::Real32));
    assert!(matches!(f.column("speed_rpm"), Some(Values::F64(_))));
    assert!(matches!(f.column("period"), Some(Values::I32 { .. })));
    let mut t = Frame::typed(&[("rdte", ColumnKind::Real32), ("period", ColumnKind::Int32)]);
    for (x, p) in [
        (1.2345678e-4f32, Some(3)),
        (f32::MAX, None),
        (f32::NAN, Some(1)),
    ] {
        t.push_row(vec![Cell::Real(x as f64), p.map_or(Cell::Empty, Cell::Int)]);
    }
    match t.column("rdte").unwrap() {
        Values::F32(v) => {
            assert_eq!(v[0], 1.2345678e-4f32);
            assert_eq!(v[1], f32::MAX);
            assert!(v[2].is_nan());
        }
        v => panic!("{v:?}"),
    }
    assert_eq!(
        t.column("period").unwrap(),
        &Values::I32 {
            values: vec![3, 0, 1],
            valid: vec![true, false, true]
        }
    );
    assert_eq!(
        t.csv(),
        "rdte,period\n1.2345678e-4,3\n3.4028235e38,\nNaN,1\n"
    );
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
