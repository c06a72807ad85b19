//! The attractor census (`[starts]`, `report::census`) and `basins`:
//!
//! 1. MWF at η = 0.25 Pa s from 48 starts: two attractors at 2700 rpm (in
//!    contact and separated), one at 1200 and at 6000 rpm, on the GPU (f32)
//!    and the CPU (f64);
//! 2. inside the overlap the two backends find the same attractors from the
//!    same starts, and no chunk size changes the classification;
//! 3. through the CLI: one row per attractor, `--all-starts`, shards merged
//!    byte-identical to one run, a killed run resumed to the same file,
//!    `basins --resolution 256` with its image.

// `!(x <= tol)` is how these tests say "beyond the tolerance, or NaN".
#![allow(clippy::neg_cmp_op_on_partial_ord)]

mod common;

use common::*;
use gearlube_gpu::config::{Config, parse_str};
use gearlube_gpu::engine::{Row, execute};
use gearlube_gpu::gpu::Gpu;
use gearlube_gpu::report::census::{PointCensus, census};
use gearlube_gpu::schedule::{Lane, grid_lanes};

use std::process::Stdio;
use std::sync::OnceLock;
use std::time::{Duration, Instant};

fn gpu32() -> &'static Gpu {
    static G: OnceLock<Gpu> = OnceLock::new();
    G.get_or_init(|| open_gpu(false))
}

/// The box: DTE within ±30 µm of static, rate within ±0.6 m/s
/// (also the defaults of the reference gear); mesh-locked stepping, so
/// that a periodic orbit is periodic in the numbers and one motion is one
/// orbit (sample-locked steps at a commensurate speed repeat their pattern
/// every few cycles and show one motion as several numerical orbits).
fn config(speeds: &str, count: u32, discard: u32, average: u32) -> Config {
    parse_str(
        &format!(
            "model = \"MWF\"\n[simulation]\ndiscard = {discard}\naverage = {average}\nstepping = \"mesh-locked\"\n[starts]\ncount = {count}\ndte_range = [-30e-6, 30e-6]\nrate_range = [-0.6, 0.6]\n[grid]\nspeed_rpm = {speeds}\n"
        ),
        "census.toml",
    )
    .expect("config")
}

fn run(cfg: &Config, gpu: Option<&Gpu>) -> (Vec<Lane>, Vec<Vec<Row>>, Vec<PointCensus>) {
    let mut sim = cfg.sim.clone();
    sim.keep_orbit = true;
    let lanes = grid_lanes(cfg).expect("lanes");
    let out = execute(&lanes, &sim, gpu, &|_, _| {}, &|| false).expect("run");
    let c = census(&lanes, &out.rows);
    (lanes, out.rows, c)
}

fn odte(rows: &[Vec<Row>], pc: &PointCensus, a: usize) -> f64 {
    rows[pc.first + pc.attractors[a][0]][0].m.odte
}

#[test]
fn two_attractors_at_2700_rpm_one_at_1200_and_6000() {
    let cfg = config("[1200.0, 2700.0, 6000.0]", 48, 20_000, 4_000);
    for (name, gpu) in [("GPU f32", Some(gpu32())), ("CPU f64", None)] {
        let (_, rows, c) = run(&cfg, gpu);
        for (pc, rpm) in c.iter().zip([1200, 2700, 6000]) {
            let desc: Vec<String> = (0..pc.attractors.len())
                .map(|a| {
                    format!(
                        "ODTE {:.4} um x {}",
                        odte(&rows, pc, a) * 1e6,
                        pc.attractors[a].len()
                    )
                })
                .collect();
            eprintln!("{name} {rpm} rpm: {desc:?}");
        }
        let n: Vec<usize> = c.iter().map(|p| p.attractors.len()).collect();
        assert_eq!(n, [1, 2, 1], "{name}: attractors per point");
        // 2700 rpm: in contact (0.51 um) and separated (2.58 um), the
        // values of the independent implementation; measured 0.5096 and
        // 2.5739 um on both backends (basins 41 and 7 of 48)
        let pc = &c[1];
        let mut v = [odte(&rows, pc, 0), odte(&rows, pc, 1)];
        v.sort_by(f64::total_cmp);
        assert!((v[0] / 0.51e-6 - 1.0).abs() <= 0.03, "{name}: {v:?}");
        assert!((v[1] / 2.58e-6 - 1.0).abs() <= 0.03, "{name}: {v:?}");
        let sep = |a: usize| rows[pc.first + pc.attractors[a][0]][0].m.separated_fraction;
        assert!(sep(0).min(sep(1)) == 0.0 && sep(0).max(sep(1)) > 0.5);
    }
}

/// The share of starts on which two censuses of the same points agree,
/// attractors matched by their members (each attractor of `a` to the one of
/// `b` holding most of its starts).
fn agreement(a: &[PointCensus], b: &[PointCensus]) -> (usize, usize) {
    let mut same = 0;
    let mut total = 0;
    for (pa, pb) in a.iter().zip(b) {
        let (sa, sb) = (pa.of_start(), pb.of_start());
        let map: Vec<usize> = (0..pa.attractors.len())
            .map(|i| {
                let mut votes = vec![0; pb.attractors.len()];
                for s in &pa.attractors[i] {
                    votes[sb[*s]] += 1;
                }
                (0..votes.len()).max_by_key(|&j| votes[j]).unwrap_or(0)
            })
            .collect();
        same += sa.iter().zip(&sb).filter(|(x, y)| map[**x] == **y).count();
        total += sa.len();
    }
    (same, total)
}

#[test]
fn gpu_f32_and_cpu_f64_sort_the_same_starts_into_the_same_attractors() {
    // four points inside the overlap of MWF at 0.25 Pa s (~1830-3930 rpm)
    let cfg = config("[2200.0, 2700.0, 3200.0, 3700.0]", 64, 20_000, 4_000);
    let (_, rg, g) = run(&cfg, Some(gpu32()));
    let (_, rc, c) = run(&cfg, None);
    for (i, (pg, pc)) in g.iter().zip(&c).enumerate() {
        let d = |rows: &[Vec<Row>], p: &PointCensus| -> Vec<String> {
            (0..p.attractors.len())
                .map(|a| {
                    format!(
                        "{:.4} um x {}",
                        odte(rows, p, a) * 1e6,
                        p.attractors[a].len()
                    )
                })
                .collect()
        };
        eprintln!("point {i}: GPU {:?}, CPU {:?}", d(&rg, pg), d(&rc, pc));
        assert_eq!(
            pg.attractors.len(),
            pc.attractors.len(),
            "point {i}: attractors"
        );
    }
    let (same, total) = agreement(&g, &c);
    eprintln!("{same} of {total} starts on the same attractor on both backends");
    // starts on a basin boundary may go either way: measured 256 of 256
    assert!(same as f64 >= 0.95 * total as f64, "{same} of {total}");
}

#[test]
fn chunks_do_not_change_the_census() {
    let cfg = config("[1200.0, 2700.0, 3700.0]", 24, 3_000, 1_000);
    let (_, _, a) = run(&cfg, Some(gpu32()));
    let mut small = cfg.clone();
    small.sim.chunk_samples = Some(7);
    let (_, _, b) = run(&small, Some(gpu32()));
    assert_eq!(a, b, "chunks of 7 and the largest");
    assert!(a.iter().any(|p| p.attractors.len() > 1), "{a:?}");
}

// ---------------------------------------------------------------------------
// 3. the CLI
// ---------------------------------------------------------------------------

/// Six points (3 speeds x 2 viscosities), 16 starts each: 96 instances.
const CLI: &str = "model = \"MWF\"\n[simulation]\ndiscard = 20000\naverage = 5000\nstepping = \"mesh-locked\"\n[starts]\ncount = 16\nseed = 7\n[grid]\nspeed_rpm = [1200.0, 2700.0, 6000.0]\nviscosity = [0.25, 0.3]\n";

#[test]
fn census_rows_all_starts_and_shards_merged() {
    let d = tempfile::tempdir().unwrap();
    let cfg = write(d.path(), "c.toml", CLI);
    let one = d.path().join("one.csv");
    let e = ok(bin()
        .args(["grid"])
        .arg(&cfg)
        .args(["--backend", "gpu", "--plot", "-o"])
        .arg(&one));
    let (h, rows) = records(&one);
    assert_eq!(
        h[..8],
        [
            "model",
            "speed_rpm",
            "viscosity",
            "film_width",
            "attractor",
            "attractors",
            "basin_fraction",
            "starts"
        ]
    );
    // one row per attractor, basins adding up to 1 per point
    let mut per_point = std::collections::BTreeMap::<String, (f64, u32, u32)>::new();
    for r in &rows {
        let e = per_point.entry(format!("{}|{}", &r[1], &r[2])).or_default();
        e.0 += r[6].parse::<f64>().unwrap();
        e.1 += r[7].parse::<u32>().unwrap();
        e.2 = r[5].parse().unwrap();
    }
    assert_eq!(per_point.len(), 6);
    for (sp, (f, n, k)) in &per_point {
        assert!((f - 1.0).abs() < 1e-9 && *n == 16, "{sp}: {f} {n}");
        let here = rows
            .iter()
            .filter(|r| format!("{}|{}", &r[1], &r[2]) == *sp)
            .count();
        assert_eq!(here as u32, *k);
    }
    assert!(rows.len() > 6, "some point has more than one attractor");
    assert!(e.contains("_attractors.png"), "{e}");
    // every start, its state and attractor
    let all = d.path().join("all.csv");
    ok(bin()
        .args(["grid"])
        .arg(&cfg)
        .args(["--backend", "gpu", "--all-starts", "-o"])
        .arg(&all));
    let (h, arows) = records(&all);
    assert_eq!(h[4..9], ["start", "dte0", "rate0", "phase0", "attractor"]);
    assert_eq!(arows.len(), 96);
    // start 0 is static equilibrium
    assert_eq!(&arows[0][4], "0");
    assert_eq!(arows[0][6].parse::<f64>().unwrap(), 0.0);
    // three shards merged: the one run's bytes (a point's starts never
    // straddle a shard: 6 points in 2 + 2 + 2)
    let mut parts = vec![];
    for i in 1..=3 {
        let p = d.path().join(format!("s{i}.csv"));
        ok(bin()
            .args(["grid"])
            .arg(&cfg)
            .args(["--backend", "gpu", "--shard", &format!("{i}/3"), "-o"])
            .arg(&p));
        parts.push(p);
    }
    let merged = d.path().join("merged.csv");
    ok(bin().arg("merge").args(&parts).arg("-o").arg(&merged));
    assert_eq!(
        std::fs::read(&one).unwrap(),
        std::fs::read(&merged).unwrap(),
        "merged census differs from one run"
    );
    // four shards of six points: 1 + 2 + 1 + 2, still whole points
    let mut parts = vec![];
    for i in 1..=4 {
        let p = d.path().join(format!("q{i}.csv"));
        ok(bin()
            .args(["grid"])
            .arg(&cfg)
            .args(["--backend", "gpu", "--shard", &format!("{i}/4"), "-o"])
            .arg(&p));
        parts.push(p);
    }
    let merged4 = d.path().join("merged4.csv");
    ok(bin().arg("merge").args(&parts).arg("-o").arg(&merged4));
    assert_eq!(
        std::fs::read(&one).unwrap(),
        std::fs::read(&merged4).unwrap()
    );
}

#[test]
fn killed_census_resumes_to_the_same_csv() {
    let d = tempfile::tempdir().unwrap();
    let cfg = write(d.path(), "c.toml", CLI);
    let full = d.path().join("full.csv");
    // blocks of 20 lanes are rounded up to whole points (32)
    ok(bin()
        .args(["grid"])
        .arg(&cfg)
        .args(["--backend", "gpu", "--block", "20", "-o"])
        .arg(&full));
    let out = d.path().join("part.csv");
    let ck = d.path().join("part.checkpoint");
    let mut child = bin()
        .args(["grid"])
        .arg(&cfg)
        .args(["--backend", "gpu", "--block", "20", "-o"])
        .arg(&out)
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    loop {
        let lines = std::fs::read_to_string(&ck)
            .map(|t| t.lines().count())
            .unwrap_or(0);
        if lines > 1 {
            break;
        }
        assert!(
            child.try_wait().unwrap().is_none(),
            "the run finished before it could be killed; make it longer"
        );
        assert!(t0.elapsed() < Duration::from_secs(120), "no progress");
        std::thread::sleep(Duration::from_millis(10));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let kept = std::fs::read_to_string(&ck).unwrap().lines().count() - 1;
    assert!(kept < 96, "all lanes were done before the kill");
    assert_eq!(kept % 16, 0, "whole points in the checkpoint: {kept} lanes");
    ok(bin()
        .args(["grid"])
        .arg(&cfg)
        .args(["--backend", "gpu", "--block", "20", "--resume", "-o"])
        .arg(&out));
    assert_eq!(
        std::fs::read(&full).unwrap(),
        std::fs::read(&out).unwrap(),
        "resumed census differs"
    );
}

#[test]
fn basins_at_256_squared_starts_on_the_software_adapter() {
    let d = tempfile::tempdir().unwrap();
    // short windows: what this checks is the pass of 65,536 instances, the
    // CSV and the image, not converged basins
    let cfg = write(
        d.path(),
        "b.toml",
        "model = \"MWF\"\n[simulation]\ndiscard = 3000\naverage = 1000\nstepping = \"mesh-locked\"\n[starts]\ndte_range = [-30e-6, 30e-6]\nrate_range = [-0.6, 0.6]\n",
    );
    let out = d.path().join("b.csv");
    let e = ok(bin()
        .args(["basins"])
        .arg(&cfg)
        .args([
            "--speed",
            "2700",
            "--resolution",
            "256",
            "--plot",
            "--backend",
            "gpu",
            "-o",
        ])
        .arg(&out));
    eprintln!("{e}");
    let (h, rows) = records(&out);
    assert_eq!(rows.len(), 65_536);
    let at = h.iter().position(|x| x == "attractor").unwrap();
    let n: std::collections::BTreeSet<u32> = rows.iter().map(|r| r[at].parse().unwrap()).collect();
    assert!(n.len() >= 2, "{n:?}");
    let png = std::fs::read(d.path().join("b.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    // a grid axis with several values is not one operating point
    let bad = write(
        d.path(),
        "x.toml",
        "[grid]\nspeed_rpm = [1000.0]\nviscosity = [0.1, 0.2]\n",
    );
    let o = bin()
        .args(["basins"])
        .arg(&bad)
        .args(["--speed", "2700", "-o"])
        .arg(d.path().join("x.csv"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("[grid] viscosity"));
}

/// Two periodic rows whose refined orbits lie 3 µm apart, weakly stable
/// (|μ1| = 0.9999, as f32 knows |μ| near 1 to ~1e-3) with an f32 residual
/// (1e-10 m): the old bound r / (1 − |μ1|) = 1e-6 m each merged them (four
/// times the sum, 8e-6 m); capped at 1e-3 of the orbit's magnitude they are
/// two attractors, and the same orbit from two starts is one.
#[test]
fn weakly_stable_orbits_micrometres_apart_are_two_attractors() {
    use gearlube_gpu::engine::{Diag, OrbitCells, Status};
    let wn = gearlube_gpu::model::Physical::default().derived().omega_n;
    let row = |e: f64| Row {
        m: Default::default(),
        status: Status::Ok,
        diag: Diag {
            period: 1,
            sections: vec![[e, 0.4]],
            orbit: Some(OrbitCells {
                dte: e,
                rate: 0.4,
                residual: 1e-10,
                iterations: 2,
                converged: true,
                multipliers: [[0.9999, 0.0], [0.2, 0.0]],
                floquet: -1.0,
                period: 1,
            }),
            ..Diag::default()
        },
    };
    let same = gearlube_gpu::report::census::same_attractor;
    assert!(
        !same(&row(3.0e-5), &row(3.3e-5), 1.0 / wn),
        "distinct orbits 3 µm apart merged"
    );
    assert!(same(&row(3.0e-5), &row(3.0e-5 + 2e-10), 1.0 / wn));
}
