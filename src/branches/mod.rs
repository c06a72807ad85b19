//! Branches of periodic orbits followed in speed (MODEL.md §12): every
//! family (one combination of the `[branches]` axes other than speed) from
//! its settled attractors at the range's two ends, each branch continued by
//! pseudo-arclength (`continuation`) on the run's own cycle map (`map`),
//! its folds, period doublings, tori and grazings located on it, a period-
//! doubled branch switched onto at every doubling up to `max_period`; the
//! overlap where two stable orbits coexist read off the branches.
//!
//! All branches of all families ask the map in the same rounds, so a run
//! of a hundred families costs about the rounds of one on a GPU.

pub mod checkpoint;
pub mod continuation;
pub mod map;
pub mod plots;
pub mod run;
pub mod shape;
pub mod tables;

use crate::schedule::Lane;
use anyhow::Result;
use continuation::{
    Branch, Control, Event, Kind, Point, Scales, half_period_apart, on_half_period,
};
use map::MapEval;

/// One family: the parameters every branch of it shares (its lane's
/// speeds unused), its index on each of the run's axes.
#[derive(Clone, Debug)]
pub struct Family {
    pub lane: Lane,
}

impl Family {
    /// z's scales for this gear: 1 µm, ω_n · 1 µm/s, 100 rpm.
    pub fn scales(&self) -> Scales {
        [1e-6, self.lane.phys.derived().omega_n * 1e-6, 100.0]
    }
}

/// Where a branch starts: a guess of a period-`period` fixed point at rpm.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Seed {
    pub family: usize,
    pub period: u32,
    pub x: [f64; 2],
    pub rpm: f64,
}

/// A followed branch: its id (order of creation), the branch it was
/// switched from, its family and period, its points and events.
#[derive(Clone, Debug)]
pub struct BranchOut {
    pub id: usize,
    pub parent: Option<usize>,
    pub family: usize,
    pub period: u32,
    pub points: Vec<Point>,
    pub events: Vec<Event>,
}

/// What a run followed.
#[derive(Clone, Debug, Default)]
pub struct Outcome {
    pub branches: Vec<BranchOut>,
    /// rounds of map evaluations, and the asks over them
    pub rounds: u32,
    pub asks: u64,
}

/// Rounds a run takes at most (a branch takes a few per point).
pub const MAX_ROUNDS: u32 = 100_000;

struct Live {
    b: Branch,
    id: usize,
    parent: Option<usize>,
    /// events already acted on
    seen: usize,
    /// points already checked against the family's other branches
    /// (`joined`)
    checked: usize,
}

/// Follows every seed's branch and the branches switched from them, all in
/// the same rounds. `stop()` true ends it with `stop::Interrupted`;
/// `progress(rounds, points so far)` after each round; `finished(family,
/// its branches)` once a family has none left to follow (a checkpoint's
/// line), its branches as the outcome holds them.
///
/// What a family's branches are depends on that family alone (each lane
/// of a round is integrated by itself, a branch's steps are its own), so
/// its branches carry ids of their own, in the order they were made in
/// it: a family's tables are the same in a run of it alone, in any shard,
/// and in a resumed run.
#[allow(clippy::too_many_arguments)]
pub fn follow(
    families: &[Family],
    seeds: &[Seed],
    ctl: &dyn Fn(&Family) -> Control,
    max_period: u32,
    eval: &mut dyn MapEval,
    stop: &(dyn Fn() -> bool + Sync),
    progress: &dyn Fn(u32, usize),
    finished: &mut dyn FnMut(usize, &[BranchOut]) -> Result<()>,
) -> Result<Outcome> {
    let mut live: Vec<Live> = seeds
        .iter()
        .enumerate()
        .map(|(id, s)| {
            let f = &families[s.family];
            Live {
                b: Branch::new(s.family, s.period, s.x, s.rpm, f.scales(), ctl(f), None),
                id,
                parent: None,
                seen: 0,
                checked: 0,
            }
        })
        .collect();
    let mut next_id = seeds.len();
    let mut done: Vec<BranchOut> = vec![];
    let mut out = Outcome::default();
    // per family, its branches once it has none left to follow
    let mut whole: Vec<Option<Vec<BranchOut>>> = vec![None; families.len()];
    hand_over(&mut whole, &mut done, &live, families, finished)?;
    while !live.is_empty() && out.rounds < MAX_ROUNDS {
        if stop() {
            return Err(crate::stop::Interrupted.into());
        }
        let asks: Vec<map::Ask> = live.iter().filter_map(|l| l.b.ask()).collect();
        let answers = eval.eval(families, &asks)?;
        out.rounds += 1;
        out.asks += asks.len() as u64;
        let mut k = 0;
        let mut spawned = vec![];
        for l in live.iter_mut() {
            if l.b.done {
                continue;
            }
            l.b.next(answers[k].clone());
            k += 1;
            // a switched branch's first step: on the period-2N orbit, not
            // back on the period-N one it was switched from
            if l.parent.is_some() && l.b.points.len() == 2 && !l.b.done {
                let p = &l.b.points[1];
                let half = l.b.period / 2;
                let apart = half_period_apart(p, l.b.period, &families[l.b.family].scales());
                if apart < 1e-4 {
                    l.b.finish(format!(
                        "the switch landed on the period-{half} orbit (its P_{half} moves it {:.1e} µm)",
                        apart
                    ));
                }
            } else if l.parent.is_some() && l.b.points.len() > 2 && !l.b.done {
                let f = &families[l.b.family];
                rejoined(&mut l.b, f);
            }
            for e in &l.b.events[l.seen..] {
                // a doubling, smooth or at grazing (a grazing event has a
                // flip vector only where a doubling's test jumped there)
                if matches!(e.kind, Kind::PeriodDoubling | Kind::Grazing)
                    && 2 * l.b.period <= max_period
                    && let Some(v) = e.flip
                {
                    let f = &families[l.b.family];
                    spawned.push(Live {
                        b: Branch::switched(
                            l.b.family,
                            &e.at,
                            2 * l.b.period,
                            v,
                            f.scales(),
                            ctl(f),
                        ),
                        id: 0,
                        parent: Some(l.id),
                        seen: 0,
                        checked: 0,
                    });
                }
                if e.kind == Kind::PeriodDoubling && 2 * l.b.period > max_period {
                    // said where the doubled branch is not followed
                }
            }
            l.seen = l.b.events.len();
        }
        joined(&mut live, &done, families);
        for mut s in spawned {
            s.id = next_id;
            next_id += 1;
            live.push(s);
        }
        let (ended, running): (Vec<Live>, Vec<Live>) = live.into_iter().partition(|l| l.b.done);
        live = running;
        for l in ended {
            done.push(BranchOut {
                id: l.id,
                parent: l.parent,
                family: l.b.family,
                period: l.b.period,
                points: l.b.points,
                events: l.b.events,
            });
        }
        hand_over(&mut whole, &mut done, &live, families, finished)?;
        let points: usize = whole
            .iter()
            .flatten()
            .flatten()
            .chain(done.iter())
            .map(|b| b.points.len())
            .sum::<usize>()
            + live.iter().map(|l| l.b.points.len()).sum::<usize>();
        progress(out.rounds, points);
    }
    for l in live.drain(..) {
        let mut b = l.b;
        b.finish(format!("{MAX_ROUNDS} rounds, the most a run takes"));
        done.push(BranchOut {
            id: l.id,
            parent: l.parent,
            family: b.family,
            period: b.period,
            points: b.points,
            events: b.events,
        });
    }
    hand_over(&mut whole, &mut done, &live, families, finished)?;
    out.branches = whole.into_iter().flatten().flatten().collect();
    Ok(out)
}

/// A switched branch that has come back onto the period-N orbit it was
/// switched from: the far end of a bubble of period doubling (the
/// period-2N orbit is born at one doubling of the period-N branch and dies
/// at another). Past it every fixed point of P_N is one of P_2N too, and
/// the continuation would follow the period-N branch again as period 2N:
/// a second stable orbit where there is one. The points on it are dropped
/// and the branch ends at the last one off it.
fn rejoined(b: &mut Branch, f: &Family) {
    let half = b.period / 2;
    let sc = f.scales();
    let on = |p: &Point| on_half_period(p, b.period, &sc);
    if !b.points.last().is_some_and(on) {
        return;
    }
    while b.points.len() > 2 && b.points.last().is_some_and(on) {
        b.points.pop();
    }
    let last = b.points.last().expect("two points").clone();
    b.events.retain(|e| e.at.s <= last.s + 1e-12);
    b.finish(format!(
        "rejoined the period-{half} orbit near {:.3} rpm: the other end of a bubble of period doubling",
        last.rpm
    ));
}

/// A branch that has come onto a branch of its family that has ended, or
/// back onto its own stretch: the two ends of a bubble of period doubling
/// each switch onto the same period-2N orbit, a long restart
/// (`continuation::CORNER_TRIES`) can land on an orbit another branch has
/// followed, and a branch that passes its bubble's far end without
/// rejoining there goes round the bubble again (on the orbit's other
/// points). Followed on, the stretch would be reported twice or more (more
/// stable orbits than there are, and its doublings switched each time).
/// The branch ends at its last point off the other, with that reason; its
/// own stretch counts from 2 z units of arclength back (a fold's two sides
/// are apart by then). Branches still being followed are not judged
/// against each other here: where two meet head-on each goes on, so that
/// nothing between them is lost, and `dedup` drops the one the other
/// covers.
fn joined(live: &mut [Live], done: &[BranchOut], families: &[Family]) {
    for l in live.iter_mut() {
        if l.b.done || l.checked >= l.b.points.len() {
            continue;
        }
        let sc = families[l.b.family].scales();
        let others: Vec<BranchView> = done
            .iter()
            .filter(|b| b.family == l.b.family && b.period == l.b.period)
            .map(|b| BranchView {
                period: b.period,
                points: &b.points,
            })
            .collect();
        let own = BranchView {
            period: l.b.period,
            points: &l.b.points,
        };
        let mut back_on_own = false;
        let first_on = (l.checked..l.b.points.len()).find(|&k| {
            let p = &l.b.points[k];
            let behind = |q: &Point| q.s < p.s - 2.0;
            back_on_own = on_branch(p, &own, &sc, Some(&behind));
            back_on_own || others.iter().any(|v| on_branch(p, v, &sc, None))
        });
        l.checked = l.b.points.len();
        let Some(k) = first_on else {
            continue;
        };
        let at = l.b.points[k].rpm;
        l.b.points.truncate(k.max(1));
        let last_s = l.b.points.last().expect("a point").s;
        l.b.events.retain(|e| e.at.s <= last_s + 1e-12);
        l.seen = l.seen.min(l.b.events.len());
        l.b.finish(if back_on_own {
            format!("came back onto its own stretch near {at:.3} rpm: the period-{} orbit followed once", l.b.period)
        } else {
            format!(
                "came onto a period-{} orbit already followed, near {at:.3} rpm{}",
                l.b.period,
                if l.b.restarted { " (past a corner)" } else { "" }
            )
        });
    }
}

/// A branch's period and points, wherever it is held.
struct BranchView<'a> {
    period: u32,
    points: &'a [Point],
}

/// Whether p lies on the polyline of a branch's points (any of the orbit's
/// N points: a period-N orbit has N fixed points of P_N), to 0.01 scaled
/// units plus a twentieth of the segment's length (the chord's sag between
/// two points of a curved branch). `keep` picks the segments looked at.
fn on_branch(
    p: &Point,
    v: &BranchView,
    sc: &Scales,
    keep: Option<&dyn Fn(&Point) -> bool>,
) -> bool {
    let z = |y: [f64; 2], rpm: f64| [y[0] / sc[0], y[1] / sc[1], rpm / sc[2]];
    let zp = z(p.x, p.rpm);
    let n = v.period as usize;
    v.points.windows(2).any(|w| {
        if keep.is_some_and(|k| !k(&w[0]) || !k(&w[1])) {
            return false;
        }
        let (lo, hi) = (w[0].rpm.min(w[1].rpm), w[0].rpm.max(w[1].rpm));
        let reach = 0.01 * sc[2];
        if p.rpm < lo - reach || p.rpm > hi + reach {
            return false;
        }
        (0..n).any(|k| {
            let at = |q: &Point| if k == 0 { q.x } else { q.orbit[k - 1] };
            let a = z(at(&w[0]), w[0].rpm);
            let b = z(at(&w[1]), w[1].rpm);
            let ab = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
            let ap = [zp[0] - a[0], zp[1] - a[1], zp[2] - a[2]];
            let len2 = ab[0] * ab[0] + ab[1] * ab[1] + ab[2] * ab[2];
            let t = if len2 > 0.0 {
                ((ap[0] * ab[0] + ap[1] * ab[1] + ap[2] * ab[2]) / len2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let d = [ap[0] - t * ab[0], ap[1] - t * ab[1], ap[2] - t * ab[2]];
            let dist = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            dist <= 0.01 + 0.05 * len2.sqrt()
        })
    })
}

/// Every family with no branch left to follow and not yet handed over:
/// its branches out of `done`, deduplicated, numbered in the family, given
/// to `finished` and kept in `whole`.
fn hand_over(
    whole: &mut [Option<Vec<BranchOut>>],
    done: &mut Vec<BranchOut>,
    live: &[Live],
    families: &[Family],
    finished: &mut dyn FnMut(usize, &[BranchOut]) -> Result<()>,
) -> Result<()> {
    for (f, slot) in whole.iter_mut().enumerate() {
        if slot.is_some() || live.iter().any(|l| l.b.family == f) {
            continue;
        }
        let (mine, rest): (Vec<BranchOut>, Vec<BranchOut>) = std::mem::take(done)
            .into_iter()
            .partition(|b| b.family == f);
        *done = rest;
        let bs = renumber(dedup(mine, families));
        finished(f, &bs)?;
        *slot = Some(bs);
    }
    Ok(())
}

/// One family's branches, in the order they were made, numbered 0, 1, …
/// in it (their parents too).
fn renumber(mut bs: Vec<BranchOut>) -> Vec<BranchOut> {
    bs.sort_by_key(|b| b.id);
    let old: Vec<usize> = bs.iter().map(|b| b.id).collect();
    for (i, b) in bs.iter_mut().enumerate() {
        b.id = i;
        // dedup drops a dropped branch's children with it, and a branch
        // that adopts a parent takes a kept one: it is always found
        b.parent = b.parent.and_then(|p| old.iter().position(|&o| o == p));
    }
    bs
}

/// A branch started at one end of the range that another reached (followed
/// across it, or switched onto at a doubling and followed to that end):
/// reported once. The switched branches stand; a started one whose start
/// lies on a branch already kept is dropped, with the branches switched
/// from it (they would repeat the kept one's); then one that another
/// covers (below); ids stay.
fn dedup(mut branches: Vec<BranchOut>, families: &[Family]) -> Vec<BranchOut> {
    let on = |a: &BranchOut, b: &BranchOut| {
        let Some(s) = b.points.first() else {
            return false;
        };
        let sc = families[b.family].scales();
        a.id != b.id
            && a.family == b.family
            && a.period == b.period
            && a.points.iter().any(|p| {
                // the same orbit, up to a cyclic shift of its points
                (p.rpm - s.rpm).abs() <= 1e-6
                    && p.orbit
                        .iter()
                        .chain([&p.x])
                        .any(|y| ((y[0] - s.x[0]) / sc[0]).hypot((y[1] - s.x[1]) / sc[1]) <= 1e-2)
            })
    };
    let mut dropped: Vec<usize> = vec![];
    let mut kept: Vec<usize> = branches
        .iter()
        .enumerate()
        .filter(|(_, b)| b.parent.is_some())
        .map(|(i, _)| i)
        .collect();
    for (i, b) in branches.iter().enumerate() {
        if b.parent.is_some() {
            continue;
        }
        if kept.iter().any(|&k| on(&branches[k], b)) {
            dropped.push(b.id);
        } else {
            kept.push(i);
        }
    }
    // a branch whose points past its first lie on another one kept, nine
    // in ten of them or more (of two that cover each other, the one made
    // first is kept): the second of two that met head-on, or one that
    // ended where it began (`joined`). Not all: the other stops at its last
    // point off a doubling where this one starts (`rejoined`), and near a
    // doubling a new branch's state moves as the root of the speed's
    // change, faster than a chord between two of its points follows
    let mut gone: Vec<bool> = branches.iter().map(|b| dropped.contains(&b.id)).collect();
    let mut adopted: Vec<(usize, Option<usize>)> = vec![];
    let mut order: Vec<usize> = (0..branches.len()).collect();
    order.sort_by_key(|&i| std::cmp::Reverse(branches[i].id));
    for i in order {
        let b = &branches[i];
        if gone[i] || b.points.is_empty() {
            continue;
        }
        // a switched branch's first point is its parent's; one left with
        // that point alone is judged by it
        let own = if b.points.len() > 1 {
            &b.points[1..]
        } else {
            &b.points[..]
        };
        let sc = families[b.family].scales();
        let covered = branches.iter().enumerate().position(|(j, o)| {
            j != i && !gone[j] && o.family == b.family && o.period == b.period && {
                let v = BranchView {
                    period: o.period,
                    points: &o.points,
                };
                let on = own.iter().filter(|p| on_branch(p, &v, &sc, None)).count();
                on * 10 >= own.len() * 9
            }
        });
        if let Some(j) = covered {
            gone[i] = true;
            dropped.push(b.id);
            // a started branch that covers a switched one is the orbit
            // born at that one's doubling: it is switched from its parent
            if b.parent.is_some() && branches[j].parent.is_none() {
                adopted.push((j, b.parent));
            }
        }
    }
    for (j, parent) in adopted {
        if branches[j].parent.is_none() && parent.is_some_and(|p| !dropped.contains(&p)) {
            branches[j].parent = parent;
        }
    }
    // and what was switched from a dropped branch, down its line
    loop {
        let more: Vec<usize> = branches
            .iter()
            .filter(|b| b.parent.is_some_and(|p| dropped.contains(&p)) && !dropped.contains(&b.id))
            .map(|b| b.id)
            .collect();
        if more.is_empty() {
            break;
        }
        dropped.extend(more);
    }
    let gone: Vec<bool> = branches.iter().map(|b| dropped.contains(&b.id)).collect();
    trim_tails(&mut branches, &gone, families);
    branches
        .into_iter()
        .filter(|b| !dropped.contains(&b.id))
        .collect()
}

/// A branch whose last stretch (two points or more) lies on another kept
/// one ends at its first point on it, as `joined` would have ended it had
/// the other ended first: two branches followed in the same rounds are
/// not judged against each other there, and a restart past a corner can
/// land on the other's orbit while both are live (MWF 0.8 Pa s: the upper
/// branch, back up from its fold, comes onto the in-contact branch at
/// 3820 rpm and follows it to its end at 3837.06 rpm, which the overlap
/// counted as two stable orbits). Of two, the one made later is cut; what
/// it had before its first point on the other stays, so nothing is lost
/// where two met head-on.
fn trim_tails(branches: &mut [BranchOut], gone: &[bool], families: &[Family]) {
    let mut order: Vec<usize> = (0..branches.len()).filter(|&i| !gone[i]).collect();
    order.sort_by_key(|&i| std::cmp::Reverse(branches[i].id));
    for i in order {
        let sc = families[branches[i].family].scales();
        // the earliest point of the tail on any other branch
        let mut cut: Option<usize> = None;
        for (j, o) in branches.iter().enumerate() {
            let b = &branches[i];
            if j == i || gone[j] || o.family != b.family || o.period != b.period {
                continue;
            }
            let v = BranchView {
                period: o.period,
                points: &o.points,
            };
            let mut k = b.points.len();
            while k > 1 && on_branch(&b.points[k - 1], &v, &sc, None) {
                k -= 1;
            }
            if b.points.len() - k >= 2 && cut.is_none_or(|c| k < c) {
                cut = Some(k);
            }
        }
        let Some(k) = cut else {
            continue;
        };
        let b = &mut branches[i];
        b.points.truncate(k + 1);
        let last = b.points.last().expect("a point").clone();
        b.events.retain(|e| e.at.s <= last.s + 1e-12);
        b.events.push(continuation::Event {
            kind: Kind::End,
            stable_before: last.stable(),
            stable_after: last.stable(),
            detail: format!(
                "came onto a period-{} orbit already followed, near {:.3} rpm",
                b.period, last.rpm
            ),
            at: last,
            flip: None,
        });
    }
}

/// The overlap of one family: the speed intervals where two or more of its
/// stable periodic orbits coexist, each end with the kind of the event (or
/// the branch's end) that bounds it.
#[derive(Clone, Debug, PartialEq)]
pub struct Overlap {
    pub family: usize,
    pub from: f64,
    pub to: f64,
    pub from_kind: String,
    pub to_kind: String,
    /// the most stable orbits coexisting inside it
    pub orbits: usize,
}

/// A branch's stable stretches as speed intervals, each end labelled by
/// the nearest event of the branch there (or `end`).
fn stable_intervals(b: &BranchOut) -> Vec<(f64, f64, String, String)> {
    let label = |rpm: f64| -> String {
        b.events
            .iter()
            .filter(|e| (e.at.rpm - rpm).abs() <= 1.0)
            .min_by(|x, y| (x.at.rpm - rpm).abs().total_cmp(&(y.at.rpm - rpm).abs()))
            .map(|e| e.kind.name().to_string())
            .unwrap_or_else(|| Kind::End.name().to_string())
    };
    let mut out = vec![];
    let mut run: Vec<&Point> = vec![];
    let flush = |run: &mut Vec<&Point>, out: &mut Vec<(f64, f64, String, String)>| {
        if run.len() >= 2 {
            let lo = run.iter().map(|p| p.rpm).fold(f64::INFINITY, f64::min);
            let hi = run.iter().map(|p| p.rpm).fold(f64::NEG_INFINITY, f64::max);
            out.push((lo, hi, label(lo), label(hi)));
        }
        run.clear();
    };
    for p in &b.points {
        if p.stable() {
            run.push(p);
        } else {
            flush(&mut run, &mut out);
        }
    }
    flush(&mut run, &mut out);
    out
}

/// The overlap of every family: where the stable stretches of its branches
/// (of any period followed) cover a speed twice or more.
pub fn overlaps(out: &Outcome, families: usize) -> Vec<Overlap> {
    let mut res = vec![];
    for f in 0..families {
        let ivs: Vec<(f64, f64, String, String)> = out
            .branches
            .iter()
            .filter(|b| b.family == f)
            .flat_map(stable_intervals)
            .collect();
        // sweep the interval ends
        let mut ends: Vec<(f64, i32, String)> = vec![];
        for (lo, hi, kl, kh) in &ivs {
            ends.push((*lo, 1, kl.clone()));
            ends.push((*hi, -1, kh.clone()));
        }
        ends.sort_by(|a, b| a.0.total_cmp(&b.0).then(b.1.cmp(&a.1)));
        let mut depth = 0;
        let mut open: Option<(f64, String, usize)> = None;
        for (x, d, k) in ends {
            depth += d;
            match (&mut open, depth >= 2) {
                (None, true) => open = Some((x, k, depth as usize)),
                (Some(o), true) => o.2 = o.2.max(depth as usize),
                (Some(_), false) => {
                    let (from, fk, n) = open.take().expect("open");
                    if x > from {
                        res.push(Overlap {
                            family: f,
                            from,
                            to: x,
                            from_kind: fk,
                            to_kind: k,
                            orbits: n,
                        });
                    }
                }
                (None, false) => {}
            }
        }
    }
    // where one stable orbit gives way to another at the same speed (a
    // doubling: the period-N orbit's stretch ends where the period-2N's
    // begins) the coverage dips for a moment: one interval
    let mut merged: Vec<Overlap> = vec![];
    for o in res {
        match merged.last_mut() {
            Some(m) if m.family == o.family && o.from - m.to <= 1e-2 => {
                m.to = o.to;
                m.to_kind = o.to_kind;
                m.orbits = m.orbits.max(o.orbits);
            }
            _ => merged.push(o),
        }
    }
    merged
}

#[cfg(test)]
mod tests;
