//! A branches run's checkpoint: the families whose branches are all
//! followed, one line each as they finish, so a stopped run (SIGINT,
//! SIGTERM, a kill) resumed with `--resume` follows only the others and
//! writes the tables an uninterrupted run writes.
//!
//! The file sits where `grid`'s does (`<name>.checkpoint`) and starts with
//! the same header (`report::checkpoint::Identity`: the config and command
//! by hash, the shard's family count, the shard, the backend, the
//! precision), so a resume by another config, shard or backend is refused
//! the same way. Each family is one JSON line; every real is the hex of
//! its f64 bits (a resumed table is byte-identical; JSON has no NaN, and
//! its decimal text is not read back bit for bit). A torn last line (a
//! kill mid-write) does not parse and is dropped. The stable points'
//! window metrics are not kept: they are computed after the following,
//! for every family, restored ones included.

use super::BranchOut;
use super::continuation::{Event, Kind, Point};
use crate::observe::moments::Metrics;
use crate::report::checkpoint::{Identity, path_for, read_body};
use anyhow::{Context, Result, anyhow};
use serde_json::{Value, json};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

/// A finished family as the checkpoint keeps it: its branches (metrics
/// aside) and the range ends where it had no periodic start.
#[derive(Clone, Debug)]
pub struct Saved {
    pub branches: Vec<BranchOut>,
    pub no_start: Vec<f64>,
}

pub struct FamilyCheckpoint {
    pub path: PathBuf,
    file: std::fs::File,
}

fn hex(xs: &[f64]) -> Value {
    Value::String(xs.iter().map(|x| format!("{:016x}", x.to_bits())).collect())
}

fn unhex(v: &Value) -> Option<Vec<f64>> {
    let s = v.as_str()?;
    if s.len() % 16 != 0 {
        return None;
    }
    (0..s.len() / 16)
        .map(|i| {
            u64::from_str_radix(s.get(16 * i..16 * i + 16)?, 16)
                .ok()
                .map(f64::from_bits)
        })
        .collect()
}

fn point_json(p: &Point) -> Value {
    let mut r = vec![p.x[0], p.x[1], p.rpm, p.residual];
    r.extend(p.jacobian.iter().flatten());
    r.extend(p.multipliers.iter().flatten());
    r.extend([p.graze_gap, p.s]);
    r.extend(p.t);
    r.extend(p.metrics.reals());
    let orbit: Vec<f64> = p.orbit.iter().flatten().copied().collect();
    json!({
        "r": hex(&r),
        "o": hex(&orbit),
        "c": p.changes,
        "st": p.metrics.status,
        "dv": p.metrics.diverged_sample,
    })
}

fn point_of(v: &Value) -> Option<Point> {
    let r = unhex(&v["r"])?;
    let o = unhex(&v["o"])?;
    if r.len() != 29 || o.len() % 2 != 0 {
        return None;
    }
    let u = |k: &str| v[k].as_u64().and_then(|x| u32::try_from(x).ok());
    let mut m = [0.0; 12];
    m.copy_from_slice(&r[17..29]);
    Some(Point {
        x: [r[0], r[1]],
        rpm: r[2],
        residual: r[3],
        jacobian: [[r[4], r[5]], [r[6], r[7]]],
        multipliers: [[r[8], r[9]], [r[10], r[11]]],
        graze_gap: r[12],
        s: r[13],
        t: [r[14], r[15], r[16]],
        metrics: Metrics::from_reals(m, u("st")?, u("dv")?),
        orbit: o.chunks(2).map(|c| [c[0], c[1]]).collect(),
        changes: u("c")?,
    })
}

fn event_json(e: &Event) -> Value {
    json!({
        "k": e.kind.name(),
        "at": point_json(&e.at),
        "b": e.stable_before,
        "a": e.stable_after,
        "d": e.detail,
        "f": e.flip.map(|f| hex(&f)),
    })
}

fn event_of(v: &Value) -> Option<Event> {
    let flip = match &v["f"] {
        Value::Null => None,
        f => {
            let f = unhex(f)?;
            Some([*f.first()?, *f.get(1)?])
        }
    };
    Some(Event {
        kind: Kind::from_name(v["k"].as_str()?)?,
        at: point_of(&v["at"])?,
        stable_before: v["b"].as_bool()?,
        stable_after: v["a"].as_bool()?,
        detail: v["d"].as_str()?.to_string(),
        flip,
    })
}

/// One finished family as its checkpoint line (no newline).
pub fn line(family: usize, s: &Saved) -> String {
    let branches: Vec<Value> = s
        .branches
        .iter()
        .map(|b| {
            json!({
                "id": b.id,
                "parent": b.parent,
                "period": b.period,
                "points": b.points.iter().map(point_json).collect::<Vec<_>>(),
                "events": b.events.iter().map(event_json).collect::<Vec<_>>(),
            })
        })
        .collect();
    json!({"family": family, "no_start": hex(&s.no_start), "branches": branches}).to_string()
}

/// A line read back, None where it is torn or not one.
pub fn parse_line(l: &str) -> Option<(usize, Saved)> {
    let v: Value = serde_json::from_str(l).ok()?;
    let family = v["family"].as_u64()? as usize;
    let branches = v["branches"]
        .as_array()?
        .iter()
        .map(|b| {
            Some(BranchOut {
                id: b["id"].as_u64()? as usize,
                parent: match &b["parent"] {
                    Value::Null => None,
                    p => Some(p.as_u64()? as usize),
                },
                family,
                period: u32::try_from(b["period"].as_u64()?).ok()?,
                points: b["points"]
                    .as_array()?
                    .iter()
                    .map(point_of)
                    .collect::<Option<_>>()?,
                events: b["events"]
                    .as_array()?
                    .iter()
                    .map(event_of)
                    .collect::<Option<_>>()?,
            })
        })
        .collect::<Option<Vec<_>>>()?;
    Some((
        family,
        Saved {
            branches,
            no_start: unhex(&v["no_start"])?,
        },
    ))
}

impl FamilyCheckpoint {
    /// A new checkpoint of `id` holding `done` in place of any old one:
    /// written beside it and renamed over it once on disk, so the old one
    /// is whole until the new one is; then open to append to.
    fn replace(output: &Path, id: &Identity, done: &BTreeMap<usize, Saved>) -> Result<Self> {
        let path = path_for(output);
        let mut text = id.header().to_string();
        text.push('\n');
        for (f, s) in done {
            text.push_str(&line(*f, s));
            text.push('\n');
        }
        let tmp = crate::report::sibling(output, ".checkpoint.tmp");
        {
            let mut f = std::fs::File::create(&tmp)
                .with_context(|| format!("cannot create {}", tmp.display()))?;
            f.write_all(text.as_bytes())?;
            f.sync_data()?;
        }
        std::fs::rename(&tmp, &path)
            .with_context(|| format!("cannot move {} to {}", tmp.display(), path.display()))?;
        let file = std::fs::OpenOptions::new()
            .append(true)
            .open(&path)
            .with_context(|| format!("cannot open {}", path.display()))?;
        Ok(FamilyCheckpoint { path, file })
    }

    pub fn create(output: &Path, id: &Identity) -> Result<Self> {
        Self::replace(output, id, &BTreeMap::new())
    }

    /// The finished families of a checkpoint of the run `id`, and the
    /// checkpoint reopened (rewritten without a torn tail); one of another
    /// run is refused (`session::Refused`, naming what differs).
    pub fn resume(output: &Path, id: &Identity) -> Result<(Self, BTreeMap<usize, Saved>)> {
        let path = path_for(output);
        let text = read_body(output, id)?;
        let mut done = BTreeMap::new();
        for l in text.lines().skip(1) {
            let Some((f, s)) = parse_line(l) else {
                break;
            };
            if f >= id.lanes {
                return Err(anyhow!(
                    "{}: family {f} of a run of {} families",
                    path.display(),
                    id.lanes
                ));
            }
            done.insert(f, s);
        }
        let ck = Self::replace(output, id, &done)?;
        Ok((ck, done))
    }

    /// A finished family, durable before the next round starts (a family
    /// finishes once a run, a sync each is nothing beside its rounds).
    pub fn append(&mut self, family: usize, s: &Saved) -> Result<()> {
        let mut l = line(family, s);
        l.push('\n');
        self.file.write_all(l.as_bytes())?;
        self.file.sync_data()?;
        Ok(())
    }

    /// The run is written: the checkpoint goes.
    pub fn finish(self) {
        drop(self.file);
        std::fs::remove_file(&self.path).ok();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn point(k: f64) -> Point {
        Point {
            x: [1e-5 * k, -0.1 / 3.0],
            rpm: 1623.4897 + k,
            residual: 3e-13,
            jacobian: [[0.1, f64::NAN], [-0.0, 1e300]],
            multipliers: [[-1.0000001, 0.0], [0.3, -0.2]],
            orbit: vec![[1.0, 2.0], [f64::INFINITY, -5e-324]],
            changes: 4,
            graze_gap: -1e-12,
            metrics: Metrics::from_reals([0.1 / 7.0; 12], 2, 17),
            s: 0.5,
            t: [0.6, 0.8, 0.0],
        }
    }

    /// Every real comes back bit for bit (NaN, infinities, subnormals,
    /// −0 included), every field in its place.
    #[test]
    fn a_family_line_reads_back_as_written() {
        let b = BranchOut {
            id: 1,
            parent: Some(0),
            family: 3,
            period: 2,
            points: vec![point(0.0), point(1.0)],
            events: vec![Event {
                kind: Kind::PeriodDoubling,
                at: point(2.0),
                stable_before: true,
                stable_after: false,
                detail: "a \"quoted\"\nline".into(),
                flip: Some([0.6, -0.8]),
            }],
        };
        let s = Saved {
            branches: vec![b],
            no_start: vec![7000.0],
        };
        let l = line(3, &s);
        let (f, back) = parse_line(&l).expect("parses");
        assert_eq!(f, 3);
        let bits = |p: &Point| {
            let v = point_json(p);
            v.to_string()
        };
        for (a, z) in s.branches[0].points.iter().zip(&back.branches[0].points) {
            assert_eq!(bits(a), bits(z));
            assert_eq!(a.jacobian[1][0].to_bits(), z.jacobian[1][0].to_bits());
            assert!(z.jacobian[0][1].is_nan());
        }
        assert_eq!(line(3, &back), l, "written again, the same line");
        assert_eq!(back.branches[0].events[0].detail, "a \"quoted\"\nline");
        assert_eq!(back.branches[0].parent, Some(0));
        assert_eq!(back.no_start, vec![7000.0]);
        // a torn line is none
        assert!(parse_line(&l[..l.len() - 1]).is_none());
        assert!(parse_line(&l[..l.len() / 2]).is_none());
    }
}
