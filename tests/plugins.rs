//! Plug-in observers (`observe::plugins`): a diagnostic as one Rust file,
//! one WGSL file and one registry line, the engine doing the rest. Tested
//! through the registered plug-in `rate` (the DTE rate's RMS and largest
//! magnitude):
//!
//! - the CPU twin's columns are what the samples it saw give, computed
//!   here from the lane's own sample hook;
//! - the GPU's equal the CPU twin's (f64: to rounding; f32: to the f32
//!   run's own spread) under both steppings and both contact-event schemes,
//!   and switching a plug-in on changes no other output bit (it is compiled
//!   out when off, and only reads the samples when on);
//! - the CLI writes its columns where the column list puts them, to CSV
//!   and Parquet, keeps them through a checkpoint, and the config refuses a
//!   name it does not know with a suggestion;
//! - every registered plug-in's WGSL has the three functions and no loop
//!   (the loop cap), and no column name is taken twice.

mod common;

use common::{bin, cpu_twin, open_gpu, write};
use gearlube_gpu::config::{Config, parse_str};
use gearlube_gpu::engine::{Integrated, Kernels, TaskOut, integrate};
use gearlube_gpu::gpu::Gpu;
use gearlube_gpu::observe::plugins;
use gearlube_gpu::schedule::{Lane, grid_lanes};
use std::sync::OnceLock;

fn gpu() -> &'static Gpu {
    static G: OnceLock<Gpu> = OnceLock::new();
    G.get_or_init(|| open_gpu(true))
}

const SCHEMES: [(&str, &str); 4] = [
    ("sample-locked", "stepped"),
    ("sample-locked", "located"),
    ("mesh-locked", "stepped"),
    ("mesh-locked", "located"),
];

/// Impacting points (2700 and 4011 rpm part the flanks at 0.25 Pa s) and
/// one in contact, a short window: the rate's extremes come from impacts.
fn config(stepping: &str, events: &str, precision: &str, observers: &str) -> Config {
    parse_str(
        &format!(
            "model = \"MWF\"\n[lubricant]\nviscosity = 0.25\n\
             [simulation]\nsubsteps = 4\ndiscard = 3000\naverage = 2000\n\
             stepping = \"{stepping}\"\ncontact_events = \"{events}\"\nprecision = \"{precision}\"\n\
             [diagnostics]\nobservers = [{observers}]\n\
             [grid]\nspeed_rpm = [1500.0, 2700.0, 4011.0]\n"
        ),
        "plugins.toml",
    )
    .expect("config")
}

fn run(lanes: &[Lane], cfg: &Config, k: Option<&Kernels>) -> Vec<TaskOut> {
    let g = k.map(|k| (gpu(), k));
    let Integrated { tasks, .. } =
        integrate(lanes, &cfg.sim, g, &|_, _| {}, &|| false).expect("integrate");
    tasks
}

#[test]
fn rate_is_what_the_samples_give() {
    for (stepping, events) in SCHEMES {
        let cfg = config(stepping, events, "f64", "\"rate\"");
        for l in grid_lanes(&cfg).expect("lanes") {
            let pts = cpu_twin::<f64>(&l, &cfg.sim, 4);
            // the same lane through the sample hook the traces use
            let p = gearlube_gpu::model::Params::<f64>::new(&l.phys, &l.opt);
            let speeds = gearlube_gpu::engine::lane_speeds::<f64>(&l, &cfg.sim, 4);
            let mut st = gearlube_gpu::stepping::fixed::<f64>(
                cfg.sim.stepping,
                cfg.sim.contact_events,
                cfg.sim.dt,
                4,
            );
            let (mut sum, mut max, mut n) = (0.0f64, 0.0f64, 0u32);
            gearlube_gpu::solver::run_lane(
                &p,
                &speeds,
                gearlube_gpu::solver::Window {
                    discard: cfg.sim.discard,
                    average: cfg.sim.average,
                },
                st.as_mut(),
                Default::default(),
                |s| {
                    sum += s.v * s.v;
                    max = max.max(s.v.abs());
                    n += 1;
                },
            );
            assert_eq!(n, cfg.sim.average);
            let what = format!("{stepping}, {events}, {} rpm", l.speeds[0]);
            assert_eq!(pts[0].extra, vec![(sum / n as f64).sqrt(), max], "{what}");
            // a rate that moves: the flanks vibrate at every point
            assert!(max > 1e-3 && pts[0].extra[0] < max, "{what}: {max}");
        }
    }
}

/// Every field but the plug-ins' columns.
fn without_extra(t: &[TaskOut]) -> Vec<TaskOut> {
    t.iter()
        .map(|t| {
            let mut t = t.clone();
            for p in &mut t.points {
                p.extra.clear();
            }
            t
        })
        .collect()
}

#[test]
fn gpu_rate_matches_the_cpu_twin() {
    for precision in ["f64", "f32"] {
        for (stepping, events) in SCHEMES {
            let on = config(stepping, events, precision, "\"rate\"");
            let off = config(stepping, events, precision, "");
            let kernels = Kernels::new(gpu(), on.sim.precision).expect("kernels");
            let mut lanes = grid_lanes(&on).expect("lanes");
            // and a lane of two speeds (a sweep's): the state is reset
            // before the second window, whose largest rate is smaller (0.175 m/s
            // against 0.197)
            lanes.push(Lane {
                speeds: vec![4011.0, 1500.0],
                ..lanes[0].clone()
            });
            let g_on = run(&lanes, &on, Some(&kernels));
            let g_off = run(&lanes, &off, Some(&kernels));
            let what = format!("{stepping}, {events}, {precision}");
            // on or off, the physics and the other observers are untouched
            assert_eq!(without_extra(&g_on), g_off, "{what}");
            assert!(g_off.iter().all(|t| t.points[0].extra.is_empty()));
            let cpu = run(&lanes, &on, None);
            let sweep = &cpu[lanes.len() - 1].points;
            assert!(
                sweep[1].extra[1] < 0.95 * sweep[0].extra[1],
                "{what}: {:?}, {:?}",
                sweep[0].extra,
                sweep[1].extra
            );
            let each = g_on.iter().zip(&cpu).enumerate().flat_map(|(i, (g, c))| {
                let twin = cpu_twin::<f32>(&lanes[i], &on.sim, 4);
                (0..g.points.len()).map(move |k| {
                    (
                        (i, k),
                        g.points[k].extra.clone(),
                        c.points[k].extra.clone(),
                        twin[k].extra.iter().map(|x| *x as f64).collect::<Vec<_>>(),
                    )
                })
            });
            for (i, g, c, twin) in each {
                assert_eq!(g.len(), 2, "{what}");
                for j in 0..2 {
                    let r = (g[j] - c[j]).abs() / c[j].abs();
                    let rt = (g[j] - twin[j]).abs() / twin[j].abs();
                    // f64: the same arithmetic in the same order on both
                    // sides, left to the drivers' rounding of the physics
                    // (measured 0 to 1e-15). f32: against the f32 twin the
                    // last bits of llvmpipe's FMA contractions (measured
                    // 1.2e-7, 1-2 ulp); against f64 the f32 trajectory
                    // itself (measured 2.6e-4 sample-locked at 1500 rpm,
                    // where 3000 samples of discard leave a transient the
                    // two roundings follow differently; 1e-6 elsewhere)
                    let (tol, tol_twin) = if precision == "f64" {
                        (1e-12, 1.0)
                    } else {
                        (1e-3, 1e-6)
                    };
                    assert!(
                        r < tol && rt < tol_twin,
                        "{what}: lane and point {i:?} column {j}: GPU {}, CPU f64 {}, f32 twin {}",
                        g[j],
                        c[j],
                        twin[j]
                    );
                }
            }
        }
    }
}

#[test]
fn cli_writes_checkpoints_and_refuses() {
    let dir = tempfile::tempdir().unwrap();
    let base = "model = \"MWF\"\n[simulation]\ndiscard = 2000\naverage = 1000\n\
                [grid]\nspeed_rpm = [2000.0, 3000.0, 4000.0, 5000.0]\nviscosity = [0.05, 0.25]\n";
    let cfg = write(
        dir.path(),
        "on.toml",
        &format!("{base}[diagnostics]\nobservers = [\"rate\"]\n"),
    );
    let plain = write(dir.path(), "off.toml", base);
    for backend in ["cpu", "gpu"] {
        let out = dir.path().join(format!("on_{backend}.csv"));
        common::ok(
            bin()
                .args(["grid"])
                .arg(&cfg)
                .arg("-o")
                .arg(&out)
                .args(["--backend", backend]),
        );
        let (h, rows) = common::records(&out);
        let at = h.iter().position(|c| c == "rate_rms").expect("rate_rms");
        assert_eq!(h[at + 1], "rate_max");
        assert_eq!(h[at - 1], "amp_3", "after the orders");
        assert_eq!(h[at + 2], "status");
        assert_eq!(rows.len(), 8);
        for r in &rows {
            let rms: f64 = r[at].parse().unwrap();
            let max: f64 = r[at + 1].parse().unwrap();
            assert!(rms > 0.0 && rms < max, "{backend}: {rms} {max}");
        }
        let m: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.path().join(format!("on_{backend}.manifest.json")))
                .unwrap(),
        )
        .unwrap();
        assert_eq!(
            m["resolved"]["simulation"]["diag"]["observers"],
            serde_json::json!(["rate"]),
            "the manifest says what ran"
        );
    }
    // off: no column, the same values for the rest
    let off = dir.path().join("off.csv");
    common::ok(
        bin()
            .args(["grid"])
            .arg(&plain)
            .arg("-o")
            .arg(&off)
            .args(["--backend", "cpu"]),
    );
    let (h_off, r_off) = common::records(&off);
    let (h_on, r_on) = common::records(&dir.path().join("on_cpu.csv"));
    assert!(!h_off.iter().any(|c| c.starts_with("rate_")));
    for (a, b) in r_off.iter().zip(&r_on) {
        for (j, name) in h_off.iter().enumerate() {
            let k = h_on.iter().position(|c| c == name).unwrap();
            assert_eq!(&a[j], &b[k], "{name}");
        }
    }
    // Parquet from the same column list
    let pq = dir.path().join("on.parquet");
    common::ok(bin().args(["grid"]).arg(&cfg).arg("-o").arg(&pq).args([
        "--backend",
        "cpu",
        "--format",
        "parquet",
    ]));
    let file = std::fs::File::open(&pq).unwrap();
    let reader = parquet::file::reader::SerializedFileReader::new(file).expect("a Parquet file");
    use parquet::file::reader::FileReader;
    let schema = reader.metadata().file_metadata().schema_descr();
    let names: Vec<&str> = schema.columns().iter().map(|c| c.name()).collect();
    assert!(names.contains(&"rate_rms") && names.contains(&"rate_max"));

    // bad names, with the CLI's one-line message
    for (value, says) in [
        ("[\"rat\"]", "did you mean \"rate\"?"),
        ("[\"rate\", \"rate\"]", "listed twice"),
        ("\"rate\"", "expected a list of observer names"),
        ("[3]", "expected an observer's name"),
    ] {
        let bad = write(
            dir.path(),
            "bad.toml",
            &format!("{base}[diagnostics]\nobservers = {value}\n"),
        );
        let o = bin().args(["grid"]).arg(&bad).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{value}: {err}");
        assert!(
            err.contains("[diagnostics] observers") && err.contains(says),
            "{value}: {err}"
        );
    }
}

#[test]
fn a_checkpoint_keeps_the_plugin_columns() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = write(
        dir.path(),
        "ck.toml",
        "model = \"MWF\"\n[simulation]\ndiscard = 20000\naverage = 10000\n\
         [diagnostics]\nobservers = [\"rate\"]\n\
         [grid]\nspeed_rpm = { from = 1500.0, to = 6000.0, count = 24 }\n",
    );
    let r = common::interrupt_and_resume(dir.path(), "grid", &cfg, 4, "INT", |_, kept| {
        assert!((4..24).contains(&kept), "{kept}");
    });
    let full = std::fs::read(&r.full).unwrap();
    assert_eq!(full, std::fs::read(&r.part).unwrap(), "resumed CSV");
    assert!(String::from_utf8_lossy(&full).contains("rate_rms"));
}

#[test]
fn registered_plugins_are_well_formed() {
    let all = plugins::all::<f64>();
    assert_eq!(all.len(), plugins::WGSL.len());
    for (p, (name, text)) in all.iter().zip(plugins::WGSL) {
        assert_eq!(p.name(), *name, "registry order");
        assert!(
            p.name()
                .chars()
                .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_'),
            "{name}: a WGSL prefix"
        );
        for f in ["reset", "add", "finish"] {
            assert!(text.contains(&format!("fn {name}_{f}(")), "{name}: {f}");
        }
        // the loop cap counts every iteration; the chunk sizing knows only
        // the lane loops
        let code: String = text
            .lines()
            .filter(|l| !l.trim_start().starts_with("//"))
            .collect::<Vec<_>>()
            .join("\n");
        for kw in ["loop", "for", "while"] {
            assert!(
                !code
                    .split(|c: char| !c.is_alphanumeric() && c != '_')
                    .any(|w| w == kw),
                "{name}: `{kw}` in a plug-in"
            );
        }
    }
    // every column once, beside every built-in one
    let diag = gearlube_gpu::observe::Diagnostics {
        lyapunov: true,
        observers: plugins::names().iter().map(|s| s.to_string()).collect(),
        ..Default::default()
    };
    let cols = gearlube_gpu::report::columns::columns(&["backlash"], true, &diag);
    let mut names: Vec<&str> = cols.iter().map(|c| c.name.as_str()).collect();
    let n = names.len();
    names.sort();
    names.dedup();
    assert_eq!(names.len(), n, "a column name taken twice");
    // offsets tile the buffers
    let off = plugins::offsets();
    let (s, c) = all.iter().fold((0, 0), |(s, c), p| {
        (s + p.state_len(), c + p.columns().len())
    });
    assert_eq!((off.state, off.columns), (s.max(1), c.max(1)));
}
