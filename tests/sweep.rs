//! Speed sweeps with continuation: jump detection on its own, the GPU
//! against the CPU on one lane pair, continuation against independent
//! static-equilibrium starts, and the plots as PNG files.
//!
//! All runs use short windows (the paper's 1e5 + 2e4 samples per speed would
//! take minutes on the software adapter): the mesh damping (ζ = 0.09 at
//! ~3.8 kHz) forgets a transient within about 0.5 ms = 50 samples, so 10,000
//! discarded samples settle a periodic point; what short windows move is
//! where exactly the jump-down end falls, which these tests never pin to a
//! value.

use gearlube_gpu::config::{self, Direction};
mod common;

use gearlube_gpu::engine::{self, Outcome, Status};
use gearlube_gpu::gpu::Gpu;
use gearlube_gpu::report::jumps::{self, JumpSummary};
use gearlube_gpu::schedule::{self, Lane};

fn gpu() -> Gpu {
    common::open_gpu(false)
}

/// DNF at the ambient viscosity: the reference case's primary resonance
/// (linear ~4611 rpm, softening) has a jump-up near 3930 rpm on the up
/// branch and an upper branch that survives far down; 1800–4400 rpm at
/// q = 1.04 is 23 speeds covering both ends of that overlap.
const PAIR: &str = r#"
model = "DNF"
[lubricant]
viscosity = 0.052
[simulation]
discard = 10000
average = 2000
[sweep]
speed_rpm = { from = 1800.0, to = 4400.0, ratio = 1.04 }
"#;

fn run(text: &str, gpu: Option<&Gpu>) -> (config::Config, Vec<Lane>, Outcome) {
    let cfg = config::parse_str(text, "test.toml").expect("valid config");
    let lanes = schedule::sweep_lanes(&cfg).expect("sweep lanes");
    let out = engine::execute(&lanes, &cfg.sim, gpu, &|_, _| {}, &|| false).expect("run");
    for r in out.rows.iter().flatten() {
        assert_eq!(
            r.status,
            Status::Ok,
            "every point of these sweeps integrates"
        );
    }
    (cfg, lanes, out)
}

fn index_of(speeds: &[f64], s: f64) -> usize {
    speeds.iter().position(|&x| x == s).expect("a grid speed")
}

#[test]
fn jump_definitions_on_synthetic_branches() {
    // ascending speeds 0..9; the up branch jumps up between 6 and 7, the
    // down branch (walking down) stays high to 3 and drops landing at 2
    let speeds: Vec<f64> = (0..10).map(|k| 1000.0 + 100.0 * k as f64).collect();
    let up = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 3.0, 2.0, 1.0];
    let down = [1.0, 1.0, 1.0, 4.0, 3.8, 3.6, 3.3, 3.0, 2.0, 1.0];
    let runs = jumps::overlap_runs(&up, &down, 0.1);
    assert_eq!(runs, vec![(3, 6)]);
    let r = jumps::region(&speeds, &up, &down, Some(runs[0]), 0.1);
    assert_eq!(r.jump_up.unwrap().0, 1700.0);
    assert_eq!(r.jump_down.unwrap().0, 1200.0);
    assert_eq!(
        (r.overlap_from_rpm, r.overlap_to_rpm, r.overlap_width_rpm),
        (1300.0, 1600.0, 300.0)
    );
    // one coinciding point inside a split region is a crossing, not a gap
    let mut d2 = down;
    d2[5] = 1.0;
    assert_eq!(jumps::overlap_runs(&up, &d2, 0.1), vec![(3, 6)]);
    // a 5% difference is no overlap at a 10% tolerance (exclusive bound)
    let near: Vec<f64> = up.iter().map(|x| x * 1.05).collect();
    assert!(jumps::overlap_runs(&up, &near, 0.1).is_empty());
}

#[test]
fn gpu_and_cpu_agree_on_one_lane_pair() {
    let g = gpu();
    let (cfg, lanes, og) = run(PAIR, Some(&g));
    let (_, _, oc) = run(PAIR, None);
    let tol = cfg.sweep.as_ref().unwrap().overlap_tolerance;
    let jg = jumps::summarize(&lanes, &og.rows, tol);
    let jc = jumps::summarize(&lanes, &oc.rows, tol);
    assert_eq!(jg.len(), 1);
    assert_eq!(jc.len(), 1);
    let (a, b) = (&jg[0], &jc[0]);
    let sp = &a.speeds;
    eprintln!("GPU {:?}\nCPU {:?}", a.primary, b.primary);
    // the pair has a primary overlap with both jumps on both backends
    for s in [a, b] {
        assert!(
            s.primary.overlap.is_some(),
            "an overlap range exists: {:?}",
            s.primary
        );
        assert!(s.primary.jump_up.is_some() && s.primary.jump_down.is_some());
    }
    // "within one speed point": the jump lands on a neighbouring grid speed
    // at most; f32 against f64 and the sensitivity of where a branch
    // falls off allow no more than that
    let k = |x: Option<(f64, f64)>| index_of(sp, x.unwrap().0) as i64;
    assert!(
        (k(a.primary.jump_up) - k(b.primary.jump_up)).abs() <= 1,
        "jump-up: GPU {:?} CPU {:?}",
        a.primary.jump_up,
        b.primary.jump_up
    );
    assert!(
        (k(a.primary.jump_down) - k(b.primary.jump_down)).abs() <= 1,
        "jump-down: GPU {:?} CPU {:?}",
        a.primary.jump_down,
        b.primary.jump_down
    );
    // the jump-up sits below the linear primary resonance (softening)
    // and well above its half (the superharmonic)
    let ju = a.primary.jump_up.unwrap().0;
    assert!(ju > 3300.0 && ju < 4611.0, "jump-up at {ju} rpm");

    // RDTE pointwise, away from the jumps: a point is compared only when it
    // lies more than 3 grid points (12% in speed) from its own branch's jump
    // (the up branch's jump-up, the down branch's jump-down, as the GPU
    // found them): a branch loses its stability at its end, so convergence
    // slows there and the last points before a jump keep a remnant of the
    // transient after the short discard; measured, the two points above
    // the jump-down differ by ~1e-3 and every other point by < 1e-7.
    // Besides, neither of its neighbouring steps changes ODTE by more than 10% on
    // either backend and either branch's ODTE at it agrees between backends
    // to 10% (i.e. both sit on the same solution). Near a jump, or where the
    // two backends land on different coexisting solutions (MODEL.md §8:
    // "never use such a point for a pointwise CPU-GPU check"), the
    // comparison would measure branch choice, not arithmetic.
    let mut compared = 0;
    let mut worst = 0.0f64;
    for (lane, (rg, rc)) in lanes.iter().zip(og.rows.iter().zip(&oc.rows)) {
        let o = |rows: &[engine::Row], k: usize| rows[k].m.odte;
        let n = rg.len();
        let jump = match lane.direction {
            Some(Direction::Up) => k(a.primary.jump_up),
            _ => k(a.primary.jump_down),
        };
        for k in 0..n {
            if (index_of(sp, lane.speeds[k]) as i64 - jump).abs() <= 3 {
                continue;
            }
            let steep = |rows: &[engine::Row]| {
                (k > 0 && jumps::split(o(rows, k), o(rows, k - 1)) > 0.1)
                    || (k + 1 < n && jumps::split(o(rows, k), o(rows, k + 1)) > 0.1)
            };
            if steep(rg) || steep(rc) || jumps::split(o(rg, k), o(rc, k)) > 0.1 {
                continue;
            }
            let (x, y) = (rg[k].m.rdte, rc[k].m.rdte);
            // RDTE ~ 200 um is dominated by the backlash and the mean
            // deflection, which both sides hold exactly: compared relative
            // to the motion's peak to peak, f32 rounding only, ~10x the
            // worst measured [1.5e-6 over the 26 points compared]
            let p2p = rc[k].m.dte_max - rc[k].m.dte_min;
            let d = (x - y).abs() / p2p;
            worst = worst.max(d);
            assert!(
                d <= 1.5e-5,
                "{:?} {} rpm: RDTE GPU {x:e} CPU {y:e} ({d:.1e} of the peak to peak)",
                lane.direction,
                lane.speeds[k]
            );
            compared += 1;
        }
    }
    // of the 46 points 14 are near a jump by the rule above and a few more
    // are steep (the superharmonic rise on the up branch near 2000 rpm);
    // demand a real comparison of the rest
    eprintln!("compared RDTE at {compared} points, worst {worst:.2e} of the peak to peak");
    assert!(compared >= 25, "only {compared} points compared");
}

#[test]
fn continuation_differs_from_static_start_inside_the_overlap() {
    let g = gpu();
    let (cfg, lanes, out) = run(PAIR, Some(&g));
    let tol = cfg.sweep.as_ref().unwrap().overlap_tolerance;
    let js: Vec<JumpSummary> = jumps::summarize(&lanes, &out.rows, tol);
    let p = &js[0].primary;
    let (lo, hi) = p.overlap.expect("overlap");
    let sp = js[0].speeds.clone();
    // a speed in the middle of the overlap and one above it
    let inside = sp[(lo + hi) / 2];
    let outside = *sp.last().unwrap();
    assert!(outside > p.overlap_to_rpm);
    // independent points from static equilibrium at both speeds (grid lanes)
    let grid: Vec<Lane> = [inside, outside]
        .iter()
        .map(|&s| Lane {
            phys: lanes[0].phys.clone(),
            opt: lanes[0].opt,
            speeds: vec![s],
            direction: None,
            ..Default::default()
        })
        .collect();
    let og = engine::execute(&grid, &cfg.sim, Some(&g), &|_, _| {}, &|| false).unwrap();
    let at = |d: Direction, s: f64| {
        let (i, l) = lanes
            .iter()
            .enumerate()
            .find(|(_, l)| l.direction == Some(d))
            .unwrap();
        out.rows[i][index_of(&l.speeds, s)].m.odte
    };
    let (u, d, s0) = (
        at(Direction::Up, inside),
        at(Direction::Down, inside),
        og.rows[0][0].m.odte,
    );
    eprintln!("{inside:.0} rpm: ODTE up {u:e} down {d:e} static start {s0:e}");
    // inside the overlap the branches differ by more than the tolerance
    // (that is what the overlap is) ...
    assert!(jumps::split(u, d) > tol);
    // ... a start from static equilibrium (flanks in contact, at rest)
    // settles on the lower, in-contact solution, i.e. the up branch's
    // (same integrator and window: only the transient's remnant after the
    // short discard differs [1.2e-3]) ...
    assert!(
        jumps::split(u, s0) < 5e-3,
        "up {u:e} vs static start {s0:e}"
    );
    // ... so the down branch's separated solution exists only because its
    // state persisted from higher speeds: continuation is real.
    assert!(
        jumps::split(d, s0) > 1.0,
        "down {d:e} vs static start {s0:e}"
    );
    // above the overlap both branches and the static start coincide: the
    // same periodic solution reached from three histories [4.0e-4 between
    // the branches, the down branch and the static start identical]
    let (u2, d2, s2) = (
        at(Direction::Up, outside),
        at(Direction::Down, outside),
        og.rows[1][0].m.odte,
    );
    eprintln!("{outside:.0} rpm: ODTE up {u2:e} down {d2:e} static start {s2:e}");
    assert!(
        jumps::split(u2, d2) < 5e-3 && jumps::split(u2, s2) < 5e-3,
        "{outside} rpm: {u2:e} {d2:e} {s2:e}"
    );
}

fn png_size(path: &std::path::Path) -> (u32, u32) {
    let b = std::fs::read(path).unwrap();
    assert_eq!(&b[..8], b"\x89PNG\r\n\x1a\n", "{} is a PNG", path.display());
    assert_eq!(&b[12..16], b"IHDR");
    let be = |o: usize| u32::from_be_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]]);
    (be(16), be(20))
}

#[test]
fn plots_are_png_files_beside_the_csv() {
    let g = gpu();
    // two viscosities x a few speeds: line plots and the overlap-vs-axis
    // plot; three viscosities add the heatmaps
    let text = r#"
model = "MWF"
[simulation]
discard = 2000
average = 500
[sweep]
speed_rpm = { from = 3000.0, to = 5000.0, ratio = 1.1 }
viscosity = [0.05, 0.1, 0.2]
"#;
    let (cfg, lanes, out) = run(text, Some(&g));
    let sw = cfg.sweep.as_ref().unwrap();
    let js = jumps::summarize(&lanes, &out.rows, sw.overlap_tolerance);
    assert_eq!(js.len(), 3);
    let csv = jumps::render(&js, &lanes, &[], 0).unwrap();
    let csv = String::from_utf8(csv).unwrap();
    assert_eq!(csv.lines().count(), 4, "a header and one row per lane pair");
    assert!(
        csv.lines()
            .next()
            .unwrap()
            .contains("primary_overlap_width_rpm")
    );
    let dir = tempfile::tempdir().unwrap();
    let files = gearlube_gpu::report::plots::sweep_plots(
        &dir.path().join("s.csv"),
        &cfg,
        &lanes,
        &out.rows,
        &js,
        &[],
        true,
    )
    .unwrap();
    let names: Vec<String> = files
        .iter()
        .map(|f| f.file_name().unwrap().to_string_lossy().to_string())
        .collect();
    for want in [
        "s_odte.png",
        "s_rdte.png",
        "s_heatmap_viscosity_up.png",
        "s_heatmap_viscosity_down.png",
        "s_overlap_viscosity.png",
        "s_odte.svg",
        "s_orders.png",
    ] {
        assert!(
            names.iter().any(|n| n == want),
            "{want} missing from {names:?}"
        );
    }
    for f in files.iter().filter(|f| f.extension().unwrap() == "png") {
        let name = f.file_name().unwrap().to_string_lossy();
        // the diagnostics' figures hold a panel per lane pair: two columns
        // of 560 px rows under a title
        let want = if name.ends_with("_orders.png") || name.ends_with("_bifurcation.png") {
            (1800, 80 + 560 * 2)
        } else {
            (1200, 760)
        };
        assert_eq!(png_size(f), want, "{name}");
    }
}
