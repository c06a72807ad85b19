//! The branches of a `branches` run followed again on the RK45 map (f64,
//! `orbit::rk45_round`, the map the independent shooting code uses), from
//! the first point of each branch the run started (switched branches are
//! switched onto again at their doublings), and every event of the two
//! side by side: the acceptance check "continuation on the RK45 map and on
//! RK4 locate the same events to 0.05% in speed" (issue 29).
//!
//!     cargo run --release --example branches_rk45 -- CONFIG RUN.csv [RTOL]
//!
//! RTOL defaults to 1e-12: at 1e-10 the RK45 map near a grazing is not
//! smooth to the corrector's 1e-12 m (its step choices change with the
//! state), and a grazing's location gives up at its bracket (7 rpm off
//! at DNF 1202 rpm; at 1e-12 it is 2e-8 from RK4's)
//!
//! RUN.csv is the `branches` output of CONFIG (its `_events.csv` beside
//! it); only its first family is followed. Prints one line per event:
//! kind, period, RK4 rpm, RK45 rpm, relative difference.

use gearlube_gpu::branches::continuation::{Control, Kind};
use gearlube_gpu::branches::map::EngineMap;
use gearlube_gpu::branches::{Family, Seed, follow};
use gearlube_gpu::config::load;
use std::path::Path;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let (Some(cfg_path), Some(run)) = (args.get(1), args.get(2)) else {
        anyhow::bail!("usage: branches_rk45 CONFIG RUN.csv [RTOL]");
    };
    let rtol: f64 = args.get(3).map_or(Ok(1e-12), |s| s.parse())?;
    let cfg = load(Path::new(cfg_path)).map_err(|e| anyhow::anyhow!("{e}"))?;
    let br = cfg.branches.clone().expect("a [branches] table");
    let fam = vec![Family {
        lane: gearlube_gpu::schedule::branch_families(&cfg).map_err(|e| anyhow::anyhow!("{e}"))?[0]
            .clone(),
    }];
    let ds = fam[0].lane.phys.derived().dte_static;
    // the run's started branches: their first points
    let mut rd = csv::Reader::from_path(run)?;
    let h = rd.headers()?.clone();
    let col = |n: &str| h.iter().position(|x| x == n).expect(n);
    let (cv, cb, cp, cper, cs, ce, cr) = (
        col("viscosity"),
        col("branch"),
        col("parent"),
        col("period"),
        col("speed_rpm"),
        col("dte"),
        col("dte_rate"),
    );
    let mut seeds: Vec<Seed> = vec![];
    let mut seen: Vec<String> = vec![];
    let mut first_visc: Option<String> = None;
    for r in rd.records() {
        let r = r?;
        let v = r[cv].to_string();
        if *first_visc.get_or_insert(v.clone()) != v {
            break;
        }
        if !r[cp].is_empty() || seen.contains(&r[cb].to_string()) {
            continue;
        }
        seen.push(r[cb].to_string());
        seeds.push(Seed {
            family: 0,
            period: r[cper].parse()?,
            // the table's dte is the state's plus the static deflection
            x: [r[ce].parse::<f64>()? - ds, r[cr].parse()?],
            rpm: r[cs].parse()?,
        });
    }
    let mut eval = EngineMap {
        sim: cfg.sim.clone(),
        round: Box::new(gearlube_gpu::orbit::rk45_round(rtol)),
        bucket: 1.25,
        tol: 1e-12,
    };
    if std::env::var("DEBUG").is_ok() {
        use gearlube_gpu::branches::map::{Ask, MapEval};
        let a = eval.eval(
            &fam,
            &[Ask {
                family: 0,
                period: seeds[0].period,
                x: seeds[0].x,
                rpm: seeds[0].rpm,
            }],
        )?;
        eprintln!("{seeds:?} -> {:?}", a[0].as_ref().map(|a| a.residual));
    }
    let t0 = std::time::Instant::now();
    let out = follow(
        &fam,
        &seeds,
        &|_| Control {
            h_min: br.step_rpm[0] / 100.0,
            h_max: br.step_rpm[1] / 100.0,
            tol: 1e-12,
            loc_tol: 1e-5,
            max_newton: 8,
            max_points: 4000,
            range: [br.from, br.to],
        },
        br.max_period,
        &mut eval,
        &|| false,
        &|_, _| {},
        &mut |_, _| Ok(()),
    )?;
    eprintln!(
        "RK45 (rtol {rtol:e}): {} branches, {} rounds, {:.0} s",
        out.branches.len(),
        out.rounds,
        t0.elapsed().as_secs_f64()
    );
    let sc = fam[0].scales();
    for b in &out.branches {
        // a switched branch: how near its points come to the orbit of
        // half its period (P_N moving them less than 1e-4 µm ends it)
        let apart = (b.parent.is_some() && b.period > 1).then(|| {
            let half = (b.period / 2) as usize;
            b.points[1..]
                .iter()
                .map(|p| {
                    let y = p.orbit[half - 1];
                    ((y[0] - p.x[0]) / sc[0]).hypot((y[1] - p.x[1]) / sc[1])
                })
                .fold(f64::INFINITY, f64::min)
        });
        eprintln!(
            "branch {} period {}: {} points, {}{}",
            b.id,
            b.period,
            b.points.len(),
            b.events.last().map_or("", |e| e.detail.as_str()),
            apart.map_or(String::new(), |a| format!(
                " (nearest its half period's orbit: {a:.1e} µm)"
            ))
        );
    }
    // DIAG=lo,hi: both maps' points in [lo, hi] rpm with their orbit's
    // nearest approach to a flank (what a grazing is located on)
    if let Ok(d) = std::env::var("DIAG") {
        let (lo, hi) = d.split_once(',').expect("DIAG=lo,hi");
        let (lo, hi): (f64, f64) = (lo.parse()?, hi.parse()?);
        let rk4 = gearlube_gpu::branches::run::compute(&cfg, None, None, None, &|| false, &|_| {})?;
        for (name, bs) in [("rk4", &rk4.out.branches), ("rk45", &out.branches)] {
            for b in bs.iter().filter(|b| b.family == 0) {
                for p in b.points.iter().filter(|p| p.rpm >= lo && p.rpm <= hi) {
                    eprintln!(
                        "{name} b{} P{} {:.4} rpm x {:.6e} {:.6e} gap {:.3e} changes {} |mu1| {:.4}",
                        b.id,
                        b.period,
                        p.rpm,
                        p.x[0],
                        p.x[1],
                        p.graze_gap,
                        p.changes,
                        p.multipliers[0][0].hypot(p.multipliers[0][1])
                    );
                }
            }
        }
    }
    // the run's events of the first family
    let ev = Path::new(run).with_file_name(format!(
        "{}_events.csv",
        Path::new(run).file_stem().unwrap().to_string_lossy()
    ));
    let mut rd = csv::Reader::from_path(&ev)?;
    let h = rd.headers()?.clone();
    let col = |n: &str| h.iter().position(|x| x == n).expect(n);
    let (cv, ck, cper, cs) = (
        col("viscosity"),
        col("kind"),
        col("period"),
        col("speed_rpm"),
    );
    let mut rk4: Vec<(String, u32, f64)> = vec![];
    for r in rd.records() {
        let r = r?;
        if Some(r[cv].to_string()) == first_visc && &r[ck] != "end" {
            rk4.push((r[ck].to_string(), r[cper].parse()?, r[cs].parse()?));
        }
    }
    let rk45: Vec<(String, u32, f64)> = out
        .branches
        .iter()
        .flat_map(|b| {
            b.events
                .iter()
                .filter(|e| e.kind != Kind::End)
                .map(move |e| (e.kind.name().to_string(), b.period, e.at.rpm))
        })
        .collect();
    let mut used = vec![false; rk45.len()];
    println!("kind,period,rk4_rpm,rk45_rpm,relative");
    for (k, p, s) in &rk4 {
        let best = rk45
            .iter()
            .enumerate()
            .filter(|(i, e)| {
                !used[*i] && e.1 == *p && (e.0 == *k || e.0 == "grazing" || k == "grazing")
            })
            .min_by(|a, b| (a.1.2 - s).abs().total_cmp(&(b.1.2 - s).abs()));
        match best {
            Some((i, e)) if (e.2 - s).abs() <= 0.01 * s => {
                used[i] = true;
                println!("{k},{p},{s:.4},{:.4},{:.2e}", e.2, (e.2 - s).abs() / s);
            }
            _ => println!("{k},{p},{s:.4},,"),
        }
    }
    for (i, e) in rk45.iter().enumerate() {
        if !used[i] {
            println!("{},{},,{:.4},", e.0, e.1, e.2);
        }
    }
    Ok(())
}
