//! The continuation on a map known in closed form: the Hénon map
//! X' = 1 − a X² + Y, Y' = b X (b = 0.3) in z's units, a = (Ω − 1000)/1000:
//! its fixed points X = (−(1 − b) ± √((1 − b)² + 4a)) / 2a meet at the fold
//! a = −(1 − b)²/4 (877.5 rpm), the upper one doubles at a = 3(1 − b)²/4
//! (1367.5 rpm), its period-2 orbit doubles at a = 0.9125 (1912.5 rpm).

use super::continuation::{Control, Kind};
use super::map::{Answer, Ask, MapEval};
use super::*;
use crate::orbit::eigenvalues;

const B: f64 = 0.3;

struct Henon;

fn step(z: [f64; 2], a: f64) -> [f64; 2] {
    [1.0 - a * z[0] * z[0] + z[1], B * z[0]]
}

impl MapEval for Henon {
    fn eval(&mut self, families: &[Family], asks: &[Ask]) -> Result<Vec<Option<Answer>>> {
        Ok(asks
            .iter()
            .map(|q| {
                let sc = families[q.family].scales();
                let a = (q.rpm - 1000.0) / 1000.0;
                let mut z = [q.x[0] / sc[0], q.x[1] / sc[1]];
                // J and ∂/∂a of the N-fold map by the chain rule
                let mut j = [[1.0, 0.0], [0.0, 1.0]];
                let mut da = [0.0, 0.0];
                let mut orbit = vec![];
                for _ in 0..q.period {
                    let m = [[-2.0 * a * z[0], 1.0], [B, 0.0]];
                    let jn = [
                        [
                            m[0][0] * j[0][0] + m[0][1] * j[1][0],
                            m[0][0] * j[0][1] + m[0][1] * j[1][1],
                        ],
                        [
                            m[1][0] * j[0][0] + m[1][1] * j[1][0],
                            m[1][0] * j[0][1] + m[1][1] * j[1][1],
                        ],
                    ];
                    let dan = [
                        m[0][0] * da[0] + m[0][1] * da[1] - z[0] * z[0],
                        m[1][0] * da[0] + m[1][1] * da[1],
                    ];
                    j = jn;
                    da = dan;
                    z = step(z, a);
                    orbit.push([z[0] * sc[0], z[1] * sc[1]]);
                }
                let f = [z[0] * sc[0] - q.x[0], z[1] * sc[1] - q.x[1]];
                // to physical units: x_i = sc_i z_i, Ω = 1000 + 1000 a
                let jp = [
                    [j[0][0], j[0][1] * sc[0] / sc[1]],
                    [j[1][0] * sc[1] / sc[0], j[1][1]],
                ];
                let wn = sc[1] / sc[0];
                Some(Answer {
                    f,
                    residual: f[0].hypot(f[1] / wn),
                    jacobian: jp,
                    multipliers: eigenvalues(jp),
                    dw: [da[0] * sc[0] / 1000.0, da[1] * sc[1] / 1000.0],
                    orbit,
                    changes: 0,
                    graze_gap: 1.0,
                    metrics: Default::default(),
                })
            })
            .collect())
    }
}

fn control() -> Control {
    Control {
        h_min: 1e-6,
        h_max: 0.1,
        tol: 1e-17,
        loc_tol: 1e-5,
        max_newton: 8,
        max_points: 5000,
        range: [800.0, 2000.0],
    }
}

fn upper(a: f64) -> [f64; 2] {
    let x = (-(1.0 - B) + ((1.0 - B).powi(2) + 4.0 * a).sqrt()) / (2.0 * a);
    [x, B * x]
}

/// The branches of the Hénon map from `seed`, doublings followed up to
/// `max_period`.
fn follow_henon(fam: &[Family], seed: Seed, max_period: u32) -> Outcome {
    follow(
        fam,
        &[seed],
        &|_| control(),
        max_period,
        &mut Henon,
        &|| false,
        &|_, _| {},
        &mut |_, _| Ok(()),
    )
    .expect("follows")
}

#[test]
fn a_fold_and_the_doublings_of_the_henon_map_are_located() {
    let fam = vec![Family {
        lane: Lane::default(),
    }];
    let sc = fam[0].scales();
    // the upper fixed point at 2000 rpm (a = 1), a little off
    let z = upper(1.0);
    let seed = Seed {
        family: 0,
        period: 1,
        x: [(z[0] + 1e-3) * sc[0], z[1] * sc[1]],
        rpm: 2000.0,
    };
    let out = follow_henon(&fam, seed, 4);
    let events: Vec<(usize, u32, Kind, f64)> = out
        .branches
        .iter()
        .flat_map(|b| {
            b.events
                .iter()
                .map(move |e| (b.id, b.period, e.kind, e.at.rpm))
        })
        .collect();
    for b in &out.branches {
        eprintln!(
            "branch {} parent {:?} period {} points {}",
            b.id,
            b.parent,
            b.period,
            b.points.len()
        );
        for e in &b.events {
            eprintln!(
                "   {} {:.6} rpm {} {}",
                e.kind.name(),
                e.at.rpm,
                e.stable_before,
                e.detail
            );
        }
    }
    eprintln!("rounds {} asks {}", out.rounds, out.asks);
    let find = |period: u32, kind: Kind| {
        events
            .iter()
            .filter(|e| e.1 == period && e.2 == kind)
            .map(|e| e.3)
            .collect::<Vec<f64>>()
    };
    // the fold where the two fixed points meet, the doubling of the upper
    assert_eq!(find(1, Kind::Fold).len(), 1, "{events:?}");
    assert!((find(1, Kind::Fold)[0] - 877.5).abs() < 1e-3, "{events:?}");
    assert_eq!(find(1, Kind::PeriodDoubling).len(), 1, "{events:?}");
    assert!(
        (find(1, Kind::PeriodDoubling)[0] - 1367.5).abs() < 1e-3,
        "{events:?}"
    );
    // the switched period-2 branch, and its own doubling at a = 0.9125
    let p2: Vec<&BranchOut> = out.branches.iter().filter(|b| b.period == 2).collect();
    assert_eq!(p2.len(), 1, "{events:?}");
    assert_eq!(p2[0].parent, Some(out.branches[0].id));
    let pd2 = find(2, Kind::PeriodDoubling);
    assert_eq!(pd2.len(), 1, "{events:?}");
    assert!((pd2[0] - 1912.5).abs() < 1e-2, "{events:?}");
    // its points are fixed points of P_2 and not of P_1
    for p in &p2[0].points[1..] {
        let y = p.orbit[0];
        assert!(((y[0] - p.x[0]) / sc[0]).abs() > 1e-4, "{p:?}");
    }
    // the multipliers at the located events
    for b in &out.branches {
        for e in &b.events {
            let m = e.at.multipliers;
            let near = |t: f64| {
                (m[0][0] - t)
                    .hypot(m[0][1])
                    .min((m[1][0] - t).hypot(m[1][1]))
            };
            match e.kind {
                Kind::Fold => assert!(near(1.0) < 1e-3, "{e:?}"),
                Kind::PeriodDoubling => assert!(near(-1.0) < 1e-3, "{e:?}"),
                _ => {}
            }
        }
    }
    // both ends: the period-1 branch from 2000 rpm around the fold back to
    // 2000 rpm, the period-4 branch at most
    let ends: Vec<&str> = out
        .branches
        .iter()
        .flat_map(|b| b.events.iter().filter(|e| e.kind == Kind::End))
        .map(|e| e.detail.as_str())
        .collect();
    assert!(ends.iter().any(|d| d.contains("edge")), "{ends:?}");
}

/// A branch whose last stretch lies on another (two branches followed in
/// the same rounds, which `joined` does not judge against each other) ends
/// at its first point on it, with that reason; the other is left whole.
/// Before `trim_tails`, MWF at 0.8 Pa s counted the in-contact branch's
/// last 17 rpm (3820–3837 rpm) as two stable orbits.
#[test]
fn a_tail_on_another_branch_is_cut_at_its_first_point_on_it() {
    let fam = vec![Family {
        lane: Lane::default(),
    }];
    let sc = fam[0].scales();
    let z = upper(1.0);
    let seed = Seed {
        family: 0,
        period: 1,
        x: [z[0] * sc[0], z[1] * sc[1]],
        rpm: 2000.0,
    };
    let out = follow_henon(&fam, seed, 1);
    let a = out.branches[0].clone();
    assert!(a.points.len() > 30, "{}", a.points.len());
    // b: ten points a unit off a's, then ten of a's own
    let mut pts: Vec<Point> = a.points[..10]
        .iter()
        .map(|p| Point {
            x: [p.x[0] + sc[0], p.x[1]],
            ..p.clone()
        })
        .collect();
    pts.extend(a.points[10..20].iter().cloned());
    let last = pts.last().unwrap().clone();
    let b = BranchOut {
        id: a.id + 1,
        parent: None,
        family: 0,
        period: 1,
        events: vec![Event {
            kind: Kind::End,
            at: last.clone(),
            stable_before: last.stable(),
            stable_after: last.stable(),
            detail: "the range's edge".into(),
            flip: None,
        }],
        points: pts,
    };
    let mut both = vec![a.clone(), b];
    trim_tails(&mut both, &[false, false], &fam);
    assert_eq!(
        both[0].points.len(),
        a.points.len(),
        "the first made is whole"
    );
    assert_eq!(
        both[1].points.len(),
        11,
        "cut at its first point on the other"
    );
    let end = both[1].events.last().unwrap();
    assert_eq!(end.kind, Kind::End);
    assert!(end.detail.contains("already followed"), "{}", end.detail);
    assert_eq!(both[1].events.len(), 1, "{:?}", both[1].events);
}
