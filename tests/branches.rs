//! `branches`: periodic orbits followed in speed (MODEL.md §12), on small
//! configs of the reference gear (DNF, fourier30, 0.25 Pa s, 4 substeps,
//! contact located, f64), where an independent shooting code puts the
//! upper branch's period doubling at 1623.5 rpm:
//!
//! 1. the doubling located, its multiplier at −1, the period-2 branch
//!    switched onto (fixed points of P_2, not of P_1) and its own doubling;
//! 2. the same doubling on the RK45 map (the reference shooting's) within
//!    0.05% in speed;
//! 3. the superharmonic's fold pair near 2000 rpm, a multiplier at +1;
//! 4. grazings located where the orbit's extremum reaches the flank;
//! 5. GPU f64 = CPU f64;
//! 6. bad configs: exit 2 naming the key.

mod common;

use common::*;
use gearlube_gpu::branches::continuation::Kind;
use gearlube_gpu::branches::map::EngineMap;
use gearlube_gpu::branches::run::{Computed, Progress, compute};
use gearlube_gpu::branches::{BranchOut, Family, Seed, follow};
use gearlube_gpu::config::{Config, parse_str};
use gearlube_gpu::engine::Kernels;
use gearlube_gpu::gpu::Gpu;
use std::sync::OnceLock;

fn gpu() -> &'static Gpu {
    static G: OnceLock<Gpu> = OnceLock::new();
    G.get_or_init(|| open_gpu(true))
}

fn config(range: (f64, f64), starts: u32) -> Config {
    parse_str(
        &format!(
            "model = \"DNF\"\n[simulation]\ndiscard = 20000\naverage = 4000\nsubsteps = 4\n\
             contact_profile = \"fourier30\"\nstepping = \"mesh-locked\"\ncontact_events = \"located\"\n\
             precision = \"f64\"\n[starts]\ncount = {starts}\nseed = 1\n\
             [branches]\nspeed_rpm = {{ from = {}, to = {} }}\nmax_period = 4\n",
            range.0, range.1
        ),
        "branches.toml",
    )
    .expect("config")
}

fn run(cfg: &Config, on_gpu: bool) -> Computed {
    let kernels = on_gpu.then(|| Kernels::new(gpu(), cfg.sim.precision).expect("kernels"));
    let g = kernels.as_ref().map(|k| (gpu(), k));
    compute(cfg, None, g, None, &|| false, &|_| {}).expect("branches")
}

fn events(c: &Computed, kind: Kind) -> Vec<(u32, f64, [[f64; 2]; 2], String)> {
    c.out
        .branches
        .iter()
        .flat_map(|b: &BranchOut| {
            b.events
                .iter()
                .filter(|e| e.kind == kind)
                .map(move |e| (b.period, e.at.rpm, e.at.multipliers, e.detail.clone()))
        })
        .collect()
}

fn near(m: [[f64; 2]; 2], t: f64) -> f64 {
    (m[0][0] - t)
        .hypot(m[0][1])
        .min((m[1][0] - t).hypot(m[1][1]))
}

/// The period-doubling cascade of the upper branch: period 1 doubles at
/// 1623.49 rpm (the shooting code: 1623.5), the switched period-2 branch
/// is made of P_2's fixed points that P_1 moves, and doubles again.
#[test]
fn the_upper_branch_doubles_and_the_doubled_branch_is_followed() {
    let c = run(&config((1550.0, 1800.0), 16), false);
    let pd = events(&c, Kind::PeriodDoubling);
    let p1: Vec<f64> = pd.iter().filter(|e| e.0 == 1).map(|e| e.1).collect();
    assert_eq!(p1.len(), 1, "{pd:?}");
    assert!((p1[0] - 1623.5).abs() <= 1e-3 * 1623.5, "{pd:?}");
    for e in &pd {
        assert!(near(e.2, -1.0) <= 1e-3, "a doubling's multiplier: {e:?}");
    }
    let two: Vec<&BranchOut> = c.out.branches.iter().filter(|b| b.period == 2).collect();
    assert_eq!(two.len(), 1, "one period-2 branch");
    assert!(two[0].parent.is_some(), "switched from the period-1 branch");
    let sc = c.families[0].scales();
    for p in &two[0].points[2..] {
        let y = p.orbit[0];
        let moved = ((y[0] - p.x[0]) / sc[0]).hypot((y[1] - p.x[1]) / sc[1]);
        assert!(
            moved > 1e-3,
            "a period-2 point that P_1 leaves where it is: {p:?}"
        );
    }
}

/// The same doubling on the RK45 map (rtol 1e-10, the reference shooting's
/// `orbit::rk45_round`): within 0.05% of RK4's at 4 substeps.
#[test]
fn the_doubling_on_the_rk45_map_is_the_rk4_maps() {
    let cfg = config((1550.0, 1800.0), 16);
    let rk4 = run(&cfg, false);
    let pd4 = events(&rk4, Kind::PeriodDoubling);
    let at4 = pd4.iter().find(|e| e.0 == 1).expect("a doubling on RK4").1;
    // the RK45 map from RK4's branch's point nearest 1650 rpm, over
    // 1600–1650 rpm (RK45 is the slow one)
    let start = rk4
        .out
        .branches
        .iter()
        .find(|b| b.period == 1 && b.events.iter().any(|e| e.kind == Kind::PeriodDoubling))
        .expect("the branch")
        .points
        .iter()
        .min_by(|a, b| (a.rpm - 1650.0).abs().total_cmp(&(b.rpm - 1650.0).abs()))
        .expect("a point")
        .clone();
    let fam = vec![Family {
        lane: rk4.families[0].lane.clone(),
    }];
    let br = cfg.branches.clone().expect("branches");
    let mut eval = EngineMap {
        sim: cfg.sim.clone(),
        round: Box::new(gearlube_gpu::orbit::rk45_round(1e-10)),
        bucket: 1.25,
        tol: 1e-12,
    };
    let out = follow(
        &fam,
        &[Seed {
            family: 0,
            period: 1,
            x: start.x,
            rpm: start.rpm,
        }],
        &|_| gearlube_gpu::branches::continuation::Control {
            h_min: br.step_rpm[0] / 100.0,
            h_max: br.step_rpm[1] / 100.0,
            tol: 1e-12,
            loc_tol: 1e-5,
            max_newton: 8,
            max_points: 400,
            range: [1600.0, 1650.0],
        },
        1,
        &mut eval,
        &|| false,
        &|_, _| {},
        &mut |_, _| Ok(()),
    )
    .expect("rk45 branch");
    let at45 = out
        .branches
        .iter()
        .flat_map(|b| b.events.iter())
        .find(|e| e.kind == Kind::PeriodDoubling)
        .expect("a doubling on RK45")
        .at
        .rpm;
    eprintln!("period doubling: RK4 {at4:.4} rpm, RK45 {at45:.4} rpm");
    assert!((at4 - at45).abs() <= 5e-4 * at45, "RK4 {at4}, RK45 {at45}");
}

/// The superharmonic's fold pair near half the resonance (DNF: 1936.6 and
/// 1998.8 rpm on the lower branch from static equilibrium): a real
/// multiplier within 1e-3 of +1 at each, stability changing across.
#[test]
fn the_superharmonic_folds_are_located() {
    let c = run(&config((1900.0, 2050.0), 1), false);
    let folds = events(&c, Kind::Fold);
    assert!(folds.len() >= 2, "{folds:?}");
    for f in &folds {
        assert!(near(f.2, 1.0) <= 1e-3, "a fold's multiplier: {f:?}");
    }
    let mut at: Vec<f64> = folds.iter().map(|f| f.1).collect();
    at.sort_by(f64::total_cmp);
    assert!(
        (at[0] - 1936.6).abs() < 1.0 && (at[at.len() - 1] - 1998.8).abs() < 1.0,
        "{at:?}"
    );
}

/// Grazings on the lower branch (DNF 1100–1400 rpm: permanent contact
/// gives way to a brief separation and back): each where the orbit's
/// extremum nearest a flank is at it, to 1e-9 m.
#[test]
fn grazings_are_located_where_the_orbit_touches_the_flank() {
    let c = run(&config((1100.0, 1400.0), 1), false);
    let g: Vec<f64> = c
        .out
        .branches
        .iter()
        .flat_map(|b| b.events.iter())
        .filter(|e| e.kind == Kind::Grazing)
        .map(|e| e.at.graze_gap)
        .collect();
    assert!(g.len() >= 2, "grazings: {g:?}");
    for x in &g {
        assert!(x.abs() <= 1e-9, "the grazing orbit {x:e} m from the flank");
    }
}

/// GPU f64 and CPU f64 follow the same branches: the same events, at the
/// same speeds to 1e-9 relative.
#[test]
fn gpu_f64_follows_the_cpus_branches() {
    let cfg = config((1600.0, 1650.0), 16);
    let (a, b) = (run(&cfg, false), run(&cfg, true));
    let ev = |c: &Computed| {
        let mut v: Vec<(u32, &'static str, f64)> = c
            .out
            .branches
            .iter()
            .flat_map(|b| {
                b.events
                    .iter()
                    .map(move |e| (b.period, e.kind.name(), e.at.rpm))
            })
            .collect();
        v.sort_by(|x, y| x.2.total_cmp(&y.2));
        v
    };
    let (ea, eb) = (ev(&a), ev(&b));
    assert_eq!(ea.len(), eb.len(), "CPU {ea:?}\nGPU {eb:?}");
    for (x, y) in ea.iter().zip(&eb) {
        assert_eq!((x.0, x.1), (y.0, y.1));
        assert!((x.2 - y.2).abs() <= 1e-9 * x.2, "CPU {x:?} GPU {y:?}");
    }
}

/// A config the command cannot run says which key, and exits 2.
#[test]
fn bad_branch_configs_exit_2_naming_the_key() {
    let d = tempfile::tempdir().unwrap();
    let base = "model = \"DNF\"\n[simulation]\nstepping = \"mesh-locked\"\nprecision = \"f64\"\n";
    for (body, key) in [
        ("[branches]\nmax_period = 2\n", "[branches] speed_rpm"),
        (
            "[branches]\nspeed_rpm = { from = 2000.0, to = 1000.0 }\n",
            "[branches] speed_rpm",
        ),
        (
            "[branches]\nspeed_rpm = [1000.0, 2000.0]\n",
            "[branches] speed_rpm",
        ),
        (
            "[branches]\nspeed_rpm = { from = 1000.0, to = 2000.0 }\nmax_period = 0\n",
            "[branches] max_period",
        ),
        (
            "[branches]\nspeed_rpm = { from = 1000.0, to = 2000.0 }\nstep_rpm = { min = 5.0, max = 1.0 }\n",
            "[branches] step_rpm",
        ),
        (
            "[branches]\nspeed_rpm = { from = 1000.0, to = 2000.0 }\nmax_periods = 2\n",
            "max_periods",
        ),
    ] {
        let c = write(d.path(), "bad.toml", &format!("{base}{body}"));
        let o = bin()
            .args(["branches"])
            .arg(&c)
            .arg("-o")
            .arg(d.path().join("b.csv"))
            .args(["--backend", "cpu", "--force"])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{body}: {err}");
        assert!(err.contains(key), "{body}: {err}");
    }
    // the schemes a map needs
    for (sim, key) in [
        (
            "stepping = \"sample-locked\"\nprecision = \"f64\"\n",
            "[simulation] stepping",
        ),
        (
            "stepping = \"mesh-locked\"\ncontact_events = \"stepped\"\nprecision = \"f64\"\n",
            "[simulation] contact_events",
        ),
        (
            "stepping = \"mesh-locked\"\nprecision = \"f32\"\n",
            "[simulation] precision",
        ),
    ] {
        let c = write(
            d.path(),
            "bad.toml",
            &format!(
                "model = \"DNF\"\n[simulation]\n{sim}[branches]\nspeed_rpm = {{ from = 1000.0, to = 2000.0 }}\n"
            ),
        );
        let o = bin()
            .args(["branches"])
            .arg(&c)
            .arg("-o")
            .arg(d.path().join("b.csv"))
            .args(["--backend", "gpu", "--force"])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{sim}: {err}");
        assert!(err.contains(key), "{sim}: {err}");
    }
}

/// The command's outputs: the three tables with their columns, the
/// manifest, and the plots.
#[test]
fn the_command_writes_its_tables_and_plots() {
    let d = tempfile::tempdir().unwrap();
    let c = write(
        d.path(),
        "b.toml",
        "model = \"DNF\"\n[lubricant]\nviscosity = 0.25\n[simulation]\ndiscard = 20000\naverage = 4000\nsubsteps = 4\n\
         contact_profile = \"fourier30\"\nstepping = \"mesh-locked\"\ncontact_events = \"located\"\nprecision = \"f64\"\n\
         [branches]\nspeed_rpm = { from = 1900.0, to = 2050.0 }\nviscosity = [0.2, 0.25]\n",
    );
    let out = d.path().join("b.csv");
    let o = bin()
        .args(["branches"])
        .arg(&c)
        .arg("-o")
        .arg(&out)
        .args(["--backend", "cpu", "--plot"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    let (h, rows) = records(&out);
    for col in [
        "model",
        "viscosity",
        "branch",
        "parent",
        "period",
        "speed_rpm",
        "stable",
        "multiplier_1_re",
        "floquet_exponent",
        "odte",
        "contact_changes",
        "arclength",
    ] {
        assert!(h.iter().any(|x| x == col), "{col} in {h:?}");
    }
    assert!(rows.len() > 10);
    let (eh, ev) = records(&d.path().join("b_events.csv"));
    assert!(
        eh.iter().any(|x| x == "kind")
            && ev
                .iter()
                .any(|r| &r[eh.iter().position(|x| x == "kind").unwrap()] == "fold")
    );
    let (oh, _) = records(&d.path().join("b_overlap.csv"));
    assert!(oh.iter().any(|x| x == "width_rpm"));
    assert!(d.path().join("b.manifest.json").exists());
    for p in ["b_odte.png", "b_multipliers.png", "b_set.png"] {
        assert!(d.path().join(p).exists(), "{p}");
    }
    // an existing output without --force is refused
    let o = bin()
        .args(["branches"])
        .arg(&c)
        .arg("-o")
        .arg(&out)
        .args(["--backend", "cpu"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
}

/// Three MWF families whose branches end in different rounds (the first
/// finished family is in the checkpoint while the others still run).
const THREE: &str = "model = \"MWF\"\n[simulation]\ndiscard = 20000\naverage = 4000\nsubsteps = 4\n\
     contact_profile = \"exact\"\nstepping = \"mesh-locked\"\ncontact_events = \"located\"\nprecision = \"f64\"\n\
     [branches]\nspeed_rpm = { from = 1200.0, to = 1400.0 }\nmax_period = 2\nviscosity = [0.25, 0.3, 0.35]\n";

fn tables(c: &Computed) -> (String, String, String) {
    let extra =
        gearlube_gpu::schedule::extra_columns(&c_cfg().branches.as_ref().expect("branches").axes);
    let (p, e, o) =
        gearlube_gpu::branches::tables::render(&c.out, &c.overlaps, &c.families, &extra);
    (p.csv(), e.csv(), o.csv())
}

fn c_cfg() -> Config {
    parse_str(THREE, "three.toml").expect("config")
}

/// A run stopped once a family is finished, resumed from its checkpoint,
/// follows only the other families and writes the tables of a run never
/// stopped, byte for byte.
#[test]
fn a_resumed_run_writes_the_tables_of_one_never_stopped() {
    use gearlube_gpu::branches::run::Keep;
    let cfg = c_cfg();
    let whole = compute(&cfg, None, None, None, &|| false, &|_| {}).expect("whole");
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("b.csv");
    let ck = d.path().join("b.checkpoint");
    let families_in = || {
        std::fs::read_to_string(&ck)
            .map(|t| t.lines().count().saturating_sub(1))
            .unwrap_or(0)
    };
    let keep = |resume| Keep {
        output: &out,
        resume,
        backend: "cpu",
    };
    let stopped = compute(
        &cfg,
        None,
        None,
        Some(keep(false)),
        &|| families_in() >= 1,
        &|_| {},
    );
    let e = stopped.err().expect("stopped");
    assert!(
        e.downcast_ref::<gearlube_gpu::stop::Interrupted>()
            .is_some(),
        "{e}"
    );
    let kept = families_in();
    assert!((1..3).contains(&kept), "{kept} of 3 families kept");
    // progress counts the restored families among the finished
    // and the stable points' windows, run after the rounds, to their end
    let first = std::sync::Mutex::new(None);
    let last = std::sync::Mutex::new(0);
    let windows = std::sync::Mutex::new(None);
    let resumed = compute(
        &cfg,
        None,
        None,
        Some(keep(true)),
        &|| false,
        &|p| match p {
            Progress::Round { families_done, .. } => {
                assert!(
                    windows.lock().unwrap().is_none(),
                    "a round after the windows"
                );
                first.lock().unwrap().get_or_insert(families_done);
                *last.lock().unwrap() = families_done;
            }
            Progress::Windows { samples, total } => {
                *windows.lock().unwrap() = Some((samples, total))
            }
        },
    )
    .expect("resumed");
    assert!(first.into_inner().unwrap().unwrap() >= kept);
    assert_eq!(last.into_inner().unwrap(), 3);
    let (samples, total) = windows
        .into_inner()
        .unwrap()
        .expect("the windows' progress");
    assert!(
        total > 0 && samples == total,
        "{samples} of {total} samples"
    );
    assert_eq!(resumed.resumed, kept);
    // the kept families are not followed again
    assert!(
        resumed.out.asks < whole.out.asks,
        "{} of {}",
        resumed.out.asks,
        whole.out.asks
    );
    let (a, b) = (tables(&whole), tables(&resumed));
    assert_eq!(a.0, b.0, "points");
    assert_eq!(a.1, b.1, "events");
    assert_eq!(a.2, b.2, "overlap");
    assert!(a.0.lines().count() > 30);
    // a checkpoint of another config is refused, naming why
    let other = parse_str(&THREE.replace("0.35]", "0.4]"), "three.toml").unwrap();
    let e = compute(&other, None, None, Some(keep(true)), &|| false, &|_| {})
        .err()
        .expect("refused");
    assert!(e.to_string().contains("different config"), "{e}");
}

/// On the command line: shards merged are the whole run's tables; an
/// interrupted run's checkpoint is neither overwritten nor ignored.
#[test]
fn branch_shards_merge_into_the_whole_runs_tables() {
    let d = tempfile::tempdir().unwrap();
    let c = write(d.path(), "three.toml", THREE);
    let run = |out: &str, extra: &[&str]| {
        bin()
            .args(["branches"])
            .arg(&c)
            .arg("-o")
            .arg(d.path().join(out))
            .args(["--backend", "cpu"])
            .args(extra)
            .output()
            .unwrap()
    };
    assert!(run("whole.csv", &[]).status.success());
    assert!(run("s2.csv", &["--shard", "2/2"]).status.success());
    assert!(run("s1.csv", &["--shard", "1/2"]).status.success());
    let o = bin()
        .args(["merge"])
        .arg(d.path().join("s2.csv"))
        .arg(d.path().join("s1.csv"))
        .arg("-o")
        .arg(d.path().join("m.csv"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for k in [".csv", "_events.csv", "_overlap.csv"] {
        let r = |n: &str| std::fs::read_to_string(d.path().join(format!("{n}{k}"))).unwrap();
        assert_eq!(r("whole"), r("m"), "{k}");
    }
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.path().join("m.manifest.json")).unwrap())
            .unwrap();
    assert_eq!(m["families"], 3);
    assert!(m["shard"].is_null());
    // one shard missing
    let o = bin()
        .args(["merge"])
        .arg(d.path().join("s2.csv"))
        .arg("-o")
        .arg(d.path().join("m2.csv"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("shard 1 of 2 missing"));
    // a checkpoint in the way: refused without --resume or --force
    std::fs::write(d.path().join("x.checkpoint"), "{}\n").unwrap();
    let o = run("x.csv", &[]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--resume to continue it"));
    // --resume of a checkpoint no run of this gearlube-gpu wrote
    let o = run("x.csv", &["--resume"]);
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    // --force starts over, and a finished run leaves no checkpoint
    assert!(run("x.csv", &["--force"]).status.success());
    assert!(!d.path().join("x.checkpoint").exists());
    assert_eq!(
        std::fs::read_to_string(d.path().join("x.csv")).unwrap(),
        std::fs::read_to_string(d.path().join("whole.csv")).unwrap()
    );
}

/// Wherever a test function changes sign between two consecutive points
/// of a branch (det(J − I): a fold, det(J + I): a doubling, the contact
/// regions' count: a grazing), an event of that kind, or a grazing (where
/// the multipliers may jump), is located between them. The superharmonic
/// of MWF at low viscosity, where a smooth fold lies 0.005 rpm from a
/// grazing and the grazing's location once stepped over it.
#[test]
fn no_test_function_changes_sign_between_points_without_an_event() {
    let cfg = parse_str(
        "model = \"MWF\"\n[simulation]\ndiscard = 20000\naverage = 4000\nsubsteps = 4\n\
         contact_profile = \"exact\"\nstepping = \"mesh-locked\"\ncontact_events = \"located\"\nprecision = \"f64\"\n\
         [branches]\nspeed_rpm = { from = 1800.0, to = 2100.0 }\nmax_period = 2\nviscosity = [0.02, 0.05]\n",
        "superharmonic.toml",
    )
    .unwrap();
    let c = compute(&cfg, None, None, None, &|| false, &|_| {}).expect("branches");
    let mut pairs = 0;
    for b in &c.out.branches {
        for w in b.points.windows(2) {
            let (p, q) = (&w[0], &w[1]);
            let (tp, tq) = (
                gearlube_gpu::branches::continuation::tests(p.jacobian, p.multipliers),
                gearlube_gpu::branches::continuation::tests(q.jacobian, q.multipliers),
            );
            let between = |k: Kind| {
                b.events.iter().any(|e| {
                    (e.kind == k || e.kind == Kind::Grazing)
                        && e.at.s >= p.s.min(q.s) - 1e-9
                        && e.at.s <= p.s.max(q.s) + 1e-9
                })
            };
            for (i, k) in [(0, Kind::Fold), (1, Kind::PeriodDoubling)] {
                if (tp[i] > 0.0) != (tq[i] > 0.0) {
                    pairs += 1;
                    assert!(
                        between(k),
                        "family {} branch {}: {k:?} test changes sign between {} and {} rpm, no event there",
                        b.family,
                        b.id,
                        p.rpm,
                        q.rpm
                    );
                }
            }
            if p.changes != q.changes {
                pairs += 1;
                assert!(
                    between(Kind::Grazing),
                    "a grazing between {} and {} rpm",
                    p.rpm,
                    q.rpm
                );
            }
        }
    }
    // the folds of both families, and their grazings
    assert!(pairs >= 4, "{pairs}");
}

/// The jump-up of MWF at 0.25 Pa s: the in-contact branch ends where its
/// orbit first touches separation (3837.05 rpm); the fold test jumps
/// through 0 there (the multipliers jump, 0.21 -> 3.4), which is a grazing,
/// not a fold: every event called a fold or a doubling has a multiplier
/// within 1e-3 of +1 or -1, and the grazing's orbit touches the flank to
/// 1e-9 m.
#[test]
fn a_test_that_jumps_at_a_grazing_is_no_fold() {
    let cfg = parse_str(
        "model = \"MWF\"\n[simulation]\ndiscard = 100000\naverage = 20000\nsubsteps = 4\n\
         contact_profile = \"exact\"\nstepping = \"mesh-locked\"\ncontact_events = \"located\"\nprecision = \"f64\"\n\
         [branches]\nspeed_rpm = { from = 3500.0, to = 4300.0 }\nmax_period = 2\n",
        "jump_up.toml",
    )
    .unwrap();
    let c = compute(&cfg, None, None, None, &|| false, &|_| {}).expect("branches");
    for (_, rpm, m, detail) in events(&c, Kind::Fold) {
        assert!(near(m, 1.0) <= 1e-3, "a fold at {rpm} rpm: {m:?} {detail}");
    }
    for (_, rpm, m, detail) in events(&c, Kind::PeriodDoubling) {
        assert!(
            near(m, -1.0) <= 1e-3,
            "a doubling at {rpm} rpm: {m:?} {detail}"
        );
    }
    let g: Vec<_> = c
        .out
        .branches
        .iter()
        .flat_map(|b| b.events.iter())
        .filter(|e| e.kind == Kind::Grazing && (e.at.rpm - 3837.05).abs() < 0.5)
        .collect();
    assert!(!g.is_empty(), "the jump-up's grazing");
    assert!(
        g.iter()
            .all(|e| e.at.graze_gap.abs() <= 1e-9 && e.detail.contains("at grazing"))
    );
}

/// MWF at 0.25 Pa s: the lower branch doubles at 2515.5 and again at
/// 2103.2 rpm, and the period-2 orbit born at one dies at the other (a
/// bubble). Past its far end every point of the period-1 branch is a fixed
/// point of P_2 too: a switched branch that followed it would count the
/// period-1 orbit twice and make an overlap of one orbit. It ends where it
/// rejoins, and no point of a period-2N branch is a period-N orbit.
#[test]
fn a_period_doubling_bubble_ends_where_it_rejoins() {
    let cfg = parse_str(
        "model = \"MWF\"\n[simulation]\ndiscard = 100000\naverage = 20000\nsubsteps = 4\n\
         contact_profile = \"exact\"\nstepping = \"mesh-locked\"\ncontact_events = \"located\"\nprecision = \"f64\"\n\
         [branches]\nspeed_rpm = { from = 1000.0, to = 7000.0 }\n",
        "bubble.toml",
    )
    .unwrap();
    let c = compute(&cfg, None, None, None, &|| false, &|_| {}).expect("branches");
    let sc = c.families[0].scales();
    let mut rejoined = 0;
    for b in c.out.branches.iter().filter(|b| b.parent.is_some()) {
        let half = (b.period / 2) as usize;
        for p in &b.points[1..] {
            let y = p.orbit[half - 1];
            let apart = ((y[0] - p.x[0]) / sc[0]).hypot((y[1] - p.x[1]) / sc[1]);
            assert!(
                apart >= 1e-4,
                "branch {} (period {}) at {} rpm is a period-{half} orbit",
                b.id,
                b.period,
                p.rpm
            );
        }
        let end = b.events.last().expect("an end");
        if end.detail.starts_with("rejoined") {
            rejoined += 1;
            // where a doubling of its parent is
            let parent = c
                .out
                .branches
                .iter()
                .find(|q| Some(q.id) == b.parent && q.family == b.family)
                .unwrap();
            assert!(
                parent
                    .events
                    .iter()
                    .any(|e| e.kind == Kind::PeriodDoubling && (e.at.rpm - end.at.rpm).abs() < 1.0),
                "rejoined at {} rpm, no doubling of its parent there",
                end.at.rpm
            );
        }
    }
    assert!(rejoined >= 1);
    // the overlap has at most three stable orbits anywhere (it had four
    // with the period-1 orbit counted twice)
    assert!(c.overlaps.iter().all(|o| o.orbits <= 3), "{:?}", c.overlaps);
}

/// Whether p lies on branch b: b's orbit (any of its N points) linearly
/// interpolated in speed between two of its points (those `keep` takes),
/// within 0.01 in the continuation's scaled units (1e-8 m in DTE, 1 rpm in
/// speed: a twentieth of the largest step, far below the µm that separates
/// two orbits at one speed).
fn lies_on(
    p: &gearlube_gpu::branches::continuation::Point,
    b: &BranchOut,
    sc: [f64; 3],
    keep: &dyn Fn(&gearlube_gpu::branches::continuation::Point) -> bool,
) -> bool {
    b.points.windows(2).any(|w| {
        let (a, c) = (&w[0], &w[1]);
        if !keep(a) || !keep(c) {
            return false;
        }
        if (c.rpm - a.rpm).abs() < 1e-9 || p.rpm < a.rpm.min(c.rpm) || p.rpm > a.rpm.max(c.rpm) {
            return false;
        }
        let t = (p.rpm - a.rpm) / (c.rpm - a.rpm);
        (0..b.period as usize).any(|k| {
            let at = |q: &gearlube_gpu::branches::continuation::Point| {
                if k == 0 { q.x } else { q.orbit[k - 1] }
            };
            let (ya, yc) = (at(a), at(c));
            let y = [ya[0] + t * (yc[0] - ya[0]), ya[1] + t * (yc[1] - ya[1])];
            ((y[0] - p.x[0]) / sc[0]).hypot((y[1] - p.x[1]) / sc[1]) < 1e-2
        })
    })
}

/// An orbit is reported once, on two families where it was not:
/// - MWF at 2.5 Pa s, 1250–1700 rpm: the lower branch's period-2 bubble
///   (born at 1273, dying at 1651 rpm) is switched onto at both of its
///   doublings, each switched branch doubles again along it, and a restart
///   past a corner can land on a branch already followed; followed to the
///   end, each of those stretches was there twice (over a hundred pairs of branches
///   shared up to 227 points);
/// - MWF at 0.25 Pa s with a 400 µm film, 1000–7000 rpm: the period-2
///   branch born at 1459 rpm passed its bubble's far end without rejoining
///   and went round the bubble eight times (508 points where 59 hold it),
///   switching its doublings each time (44 branches for 8).
///
/// No two branches of a family share more than one point, and no branch
/// comes back onto its own stretch.
#[test]
fn no_orbit_is_reported_twice() {
    let head = "model = \"MWF\"\n[simulation]\ndiscard = 20000\naverage = 4000\n\
         substeps = 4\ncontact_profile = \"exact\"\nstepping = \"mesh-locked\"\ncontact_events = \"located\"\n\
         precision = \"f64\"\n";
    for (lub, range) in [
        ("viscosity = 2.5", "from = 1250.0, to = 1700.0"),
        (
            "viscosity = 0.25\nfilm_width = 4e-4",
            "from = 1000.0, to = 7000.0",
        ),
    ] {
        let cfg = parse_str(
            &format!(
                "{head}[lubricant]\n{lub}\n[branches]\nspeed_rpm = {{ {range} }}\nmax_period = 4\nmetrics = \"orbit\"\n"
            ),
            "once.toml",
        )
        .unwrap();
        let c = run(&cfg, false);
        let sc = c.families[0].scales();
        let bs = &c.out.branches;
        assert!(
            bs.iter().any(|b| b.period == 4),
            "{lub}: the bubble's own doublings followed"
        );
        let mut shared = vec![];
        for (i, a) in bs.iter().enumerate() {
            let back = a
                .points
                .iter()
                .filter(|p| lies_on(p, a, sc, &|q| q.s < p.s - 2.0))
                .count();
            if back > 0 {
                shared.push((a.id, a.id, a.period, back));
            }
            for b in &bs[i + 1..] {
                if a.period != b.period {
                    continue;
                }
                for (on, of) in [(a, b), (b, a)] {
                    let n = of
                        .points
                        .iter()
                        .filter(|p| lies_on(p, on, sc, &|_| true))
                        .count();
                    if n > 1 {
                        shared.push((of.id, on.id, of.period, n));
                    }
                }
            }
        }
        assert!(
            shared.is_empty(),
            "{lub}: (branch, on branch, period, points shared): {shared:?}"
        );
    }
}

/// The stable points' windows on the CPU path are read off one period of
/// each orbit (`MeshLocked::with_replay`); integrated through from the same
/// fixed points they give the same metrics, to what the fixed point itself
/// is known to. A converged x0 leaves P_N(x0) − x0 = r (the point's
/// residual, ~1e-12 m here): the window integrated through drifts by it
/// every period, towards the true fixed point |r| / (1 − |μ|) away, and a
/// drift at a cycle's start can grow several times within the cycle; the
/// replay repeats x0's period. Measured: at most 1.9e-10 m on a DTE metric
/// (the window's minimum at 1623.7 rpm, |μ| = 0.9988 next to the
/// doubling), 3e-8 relative on the others. Held to 1e-9 m and 1e-7: RK4 at these settings is itself
/// ~1e-9 m off an accurate solver on RDTE (MODEL.md §8: 1e-5 relative),
/// and a replay that handed out the wrong legs, or one period's legs for
/// an orbit of another period, moves the metrics by percents.
#[test]
fn a_window_read_off_one_period_is_the_window_integrated_through() {
    use gearlube_gpu::branches::run::window_task;
    use gearlube_gpu::engine::{integrate, integrate_orbit_windows};
    use gearlube_gpu::observe::Diagnostics;
    let cfg = config((1550.0, 1800.0), 16);
    let c = run(&cfg, false);
    let (mut tasks, mut periods, mut got) = (vec![], vec![], vec![]);
    for b in &c.out.branches {
        for p in b.points.iter().filter(|p| p.stable()) {
            tasks.push(window_task(&c.families[b.family], p));
            periods.push(b.period);
            got.push(p.metrics);
        }
    }
    assert!(periods.contains(&1) && periods.contains(&2), "{periods:?}");
    let sim = gearlube_gpu::config::Simulation {
        discard: 0,
        diag: Diagnostics::none(),
        ..cfg.sim.clone()
    };
    let through = integrate(&tasks, &sim, None, &|_, _| {}, &|| false).expect("windows");
    let replayed = integrate_orbit_windows(&tasks, &periods, &sim, None, &|_, _| {}, &|| false)
        .expect("replay");
    let (mut dte, mut rest) = (0f64, 0f64);
    for ((t, r), g) in through.tasks.iter().zip(&replayed.tasks).zip(&got) {
        let (a, b) = (t.points[0].m, r.points[0].m);
        assert_eq!(b, *g, "the run's metrics are the replayed windows'");
        for (k, (x, y)) in a.reals().iter().zip(b.reals()).enumerate() {
            if k < 6 {
                dte = dte.max((x - y).abs());
            } else {
                rest = rest.max((x - y).abs() / x.abs().max(1e-300));
            }
        }
    }
    eprintln!(
        "{} windows: DTE metrics within {dte:e} m, the rest {rest:e} relative",
        tasks.len()
    );
    assert!(dte <= 1e-9, "the DTE metrics {dte:e} m apart");
    assert!(rest <= 1e-7, "the other metrics {rest:e} relative");
}

/// MWF at 0.7075 Pa s: the upper branch, followed down from 5100 rpm,
/// doubles at grazing at 4920.09 rpm, where its orbit's extremum is
/// 5.6e-11 m from the flank. Every restart's corrector two-cycled across
/// the corner (1.7e-7 → 3.8e-9 → 1.7e-7 m): before Newton's update past a
/// corner was halved until |F| falls (`continuation::DAMPINGS`) the branch
/// ended at 4920.08 rpm "past a corner (7 restarts)"; now it goes on,
/// unstable, to the range's edge.
#[test]
fn the_upper_branch_passes_its_doubling_at_grazing() {
    let cfg = parse_str(
        "model = \"MWF\"\n[lubricant]\nviscosity = 0.7075\n[simulation]\ndiscard = 100000\naverage = 20000\n\
         substeps = 4\ncontact_profile = \"exact\"\nstepping = \"mesh-locked\"\ncontact_events = \"located\"\n\
         precision = \"f64\"\n[branches]\nspeed_rpm = { from = 4500.0, to = 5100.0 }\nmax_period = 2\n\
         metrics = \"orbit\"\n",
        "corner.toml",
    )
    .unwrap();
    let c = compute(&cfg, None, None, None, &|| false, &|_| {}).expect("branches");
    let upper = c
        .out
        .branches
        .iter()
        .find(|b| b.period == 1 && b.points[0].rpm > 5000.0)
        .expect("the upper branch");
    let graze = upper
        .events
        .iter()
        .find(|e| e.kind == Kind::Grazing && e.detail.contains("restarted on its far side"))
        .unwrap_or_else(|| panic!("no restart past the corner: {:#?}", upper.events));
    assert!((graze.at.rpm - 4920.09).abs() < 0.1, "{}", graze.at.rpm);
    assert!(
        graze.detail.contains("period doubling at grazing"),
        "{}",
        graze.detail
    );
    assert!(!graze.stable_after, "the far side unstable");
    assert!(
        upper.points.iter().any(|p| p.rpm < 4900.0),
        "followed past it"
    );
    let end = upper.events.last().unwrap();
    assert!(
        end.kind == Kind::End && end.detail.contains("edge") && end.at.rpm == 4500.0,
        "{} at {}",
        end.detail,
        end.at.rpm
    );
}
