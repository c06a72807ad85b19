//! Result rows as CSV: one row per operating point.

use crate::config::Direction;
use crate::config::param_spec;
use crate::engine::{Row, Status};
use crate::schedule::Lane;
use anyhow::Result;

pub use crate::solver::reduce::METRIC_NAMES as METRIC_COLUMNS;

pub fn header(extra: &[&str], sweep: bool) -> Vec<String> {
    let mut h: Vec<String> = ["model", "speed_rpm", "viscosity", "film_width"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    h.extend(extra.iter().map(|s| s.to_string()));
    if sweep {
        h.push("direction".into());
    }
    h.extend(METRIC_COLUMNS.iter().map(|s| s.to_string()));
    h.push("status".into());
    h.push("diverged_sample".into());
    h
}

fn num(x: f64) -> String {
    if x.is_finite() {
        format!("{x:e}")
    } else {
        "NaN".into()
    }
}

pub fn record(lane: &Lane, k: usize, row: &Row, extra: &[&str], sweep: bool) -> Vec<String> {
    let mut phys = lane.phys.clone();
    let mut r = vec![
        lane.opt.model.name().to_string(),
        format!("{}", lane.speeds[k]),
        format!("{}", lane.phys.viscosity),
        format!("{}", lane.phys.film_width),
    ];
    for key in extra {
        r.push(format!(
            "{}",
            *(param_spec(key).expect("known").field)(&mut phys)
        ));
    }
    if sweep {
        r.push(match lane.direction {
            Some(Direction::Down) => "down".into(),
            _ => "up".into(),
        });
    }
    let m = &row.m;
    let ok = row.status == Status::Ok;
    for x in m.reals() {
        r.push(if ok { num(x) } else { "NaN".into() });
    }
    r.push(row.status.name().into());
    r.push(if row.status == Status::Diverged {
        m.diverged_sample.to_string()
    } else {
        String::new()
    });
    r
}

/// The whole CSV as bytes.
pub fn render(lanes: &[Lane], rows: &[Vec<Row>], extra: &[&str], sweep: bool) -> Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(vec![]);
    w.write_record(header(extra, sweep))?;
    for (lane, lr) in lanes.iter().zip(rows) {
        for (k, row) in lr.iter().enumerate() {
            w.write_record(record(lane, k, row, extra, sweep))?;
        }
    }
    Ok(w.into_inner()?)
}
