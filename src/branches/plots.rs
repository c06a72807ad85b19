//! The branches run's figures: ODTE against speed (the paper's figure,
//! every branch of every family: stable solid, unstable dashed, the events
//! marked, a sweep's rows over them with `--compare`), the leading
//! multiplier's modulus against speed with the unit line, and over a swept
//! axis the bifurcation set: each kind of event at its speed and the
//! family's value, the overlap shaded.

use super::continuation::Kind;
use super::{BranchOut, Family, Outcome, Overlap};
use crate::report::chart::e;
use anyhow::Result;
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use std::path::Path;

type Chart<'a, 'b> =
    ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// The legend in its box, then the file written.
fn legend_and_present<'a, 'b: 'a>(
    chart: &mut Chart<'a, 'b>,
    root: &DrawingArea<BitMapBackend<'b>, Shift>,
    font: u32,
) -> Result<()> {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", font))
        .draw()
        .map_err(e)?;
    root.present().map_err(e)?;
    Ok(())
}

/// Families named in a legend at most: past this a legend would cover the
/// branches (a set of a hundred viscosities), and the colours repeat anyway.
const MAX_LEGEND: usize = 12;

const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];

fn kind_colour(k: Kind) -> RGBColor {
    match k {
        Kind::Fold => RGBColor(214, 39, 40),
        Kind::PeriodDoubling => RGBColor(44, 160, 44),
        Kind::NeimarkSacker => RGBColor(148, 103, 189),
        Kind::Grazing => RGBColor(255, 127, 14),
        Kind::End => RGBColor(90, 90, 90),
    }
}

/// A family's label: its model and values.
pub fn family_label(f: &Family) -> String {
    format!(
        "{} η {} Pa s, film {} µm",
        f.lane.opt.model.name(),
        f.lane.phys.viscosity,
        f.lane.phys.film_width * 1e6
    )
}

/// A branch's points split into runs of one stability: (stable, [(rpm, y)]).
fn runs(
    b: &BranchOut,
    y: &dyn Fn(&super::continuation::Point) -> f64,
) -> Vec<(bool, Vec<(f64, f64)>)> {
    let mut out: Vec<(bool, Vec<(f64, f64)>)> = vec![];
    for p in &b.points {
        let s = p.stable();
        let xy = (p.rpm, y(p));
        match out.last_mut() {
            Some((st, v)) if *st == s => v.push(xy),
            _ => {
                // the runs share their boundary point
                if let Some((_, v)) = out.last() {
                    let last = *v.last().expect("a point");
                    out.push((s, vec![last, xy]));
                } else {
                    out.push((s, vec![xy]));
                }
            }
        }
    }
    out
}

/// ODTE (µm) against speed: every branch, the events, a sweep's rows.
pub fn odte(
    png: &Path,
    out: &Outcome,
    families: &[Family],
    compare: &[(usize, f64, f64, bool)],
) -> Result<()> {
    let y = |p: &super::continuation::Point| p.metrics.odte * 1e6;
    let pts: Vec<(f64, f64)> = out
        .branches
        .iter()
        .flat_map(|b| b.points.iter().map(move |p| (p.rpm, y(p))))
        .chain(compare.iter().map(|c| (c.1, c.2 * 1e6)))
        .filter(|p| p.1.is_finite())
        .collect();
    if pts.is_empty() {
        return Ok(());
    }
    let (x0, x1) = pts.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, p| {
        (a.0.min(p.0), a.1.max(p.0))
    });
    let (y0, y1) = pts.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, p| {
        (a.0.min(p.1), a.1.max(p.1))
    });
    let root = BitMapBackend::new(png, (1400, 900)).into_drawing_area();
    root.fill(&WHITE).map_err(e)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "Periodic branches: ODTE against speed (solid stable, dashed unstable)",
            ("sans-serif", 24),
        )
        .margin(14)
        // room for the last speed tick, which sits on the right edge
        .margin_right(40)
        .x_label_area_size(48)
        .y_label_area_size(80)
        .build_cartesian_2d(x0..x1, (y0 * 0.9).max(0.0)..(y1 * 1.05))
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_label_formatter(&|x| format!("{x:.0}"))
        .x_desc("pinion speed (rpm)")
        .y_desc("ODTE (µm)")
        .label_style(("sans-serif", 16))
        .axis_desc_style(("sans-serif", 18))
        .draw()
        .map_err(e)?;
    // the event labels drawn, where (backend pixels)
    let mut drawn: Vec<(i32, i32)> = vec![];
    for (fi, f) in families.iter().enumerate() {
        let col = PALETTE[fi % PALETTE.len()];
        let mut label = (families.len() <= MAX_LEGEND).then(|| family_label(f));
        for b in out.branches.iter().filter(|b| b.family == fi) {
            branch_lines(&mut chart, b, &y, col, 3, &mut label)?;
            for ev in b.events.iter().filter(|ev| ev.kind != Kind::End) {
                let c = kind_colour(ev.kind);
                let at = (ev.at.rpm, y(&ev.at));
                chart
                    .draw_series([Circle::new(at, 6, c.filled())])
                    .map_err(e)?;
                // a label where none is yet: in a cluster of events a few
                // rpm apart the first speaks for the rest (each keeps its
                // marker; the events table has them all)
                let (px, py) = chart.backend_coord(&at);
                if drawn
                    .iter()
                    .any(|&(qx, qy): &(i32, i32)| (px - qx).abs() < 90 && (py - qy).abs() < 15)
                {
                    continue;
                }
                drawn.push((px, py));
                chart
                    .draw_series([Text::new(
                        format!("{} {:.1}", short(ev.kind), ev.at.rpm),
                        (at.0, at.1),
                        ("sans-serif", 13).into_font().color(&c),
                    )])
                    .map_err(e)?;
            }
        }
        let cmp: Vec<(f64, f64)> = compare
            .iter()
            .filter(|c| c.0 == fi)
            .map(|c| (c.1, c.2 * 1e6))
            .collect();
        if !cmp.is_empty() {
            chart
                .draw_series(
                    cmp.into_iter()
                        .map(|p| Cross::new(p, 4, col.stroke_width(1))),
                )
                .map_err(e)?;
        }
    }
    if families.len() > MAX_LEGEND {
        root.present().map_err(e)?;
        return Ok(());
    }
    legend_and_present(&mut chart, &root, 15)
}

/// A branch's runs in its family's colour, solid where stable (`width`)
/// and dashed where not; the first run drawn takes `label` (the family's
/// legend entry), if it is still there.
fn branch_lines<'a, 'b: 'a>(
    chart: &mut Chart<'a, 'b>,
    b: &BranchOut,
    y: &dyn Fn(&super::continuation::Point) -> f64,
    col: RGBColor,
    width: u32,
    label: &mut Option<String>,
) -> Result<()> {
    for (stable, v) in runs(b, y) {
        let style = col.stroke_width(if stable { width } else { 2 });
        let s = if stable {
            chart.draw_series(LineSeries::new(v, style)).map_err(e)?
        } else {
            chart
                .draw_series(DashedLineSeries::new(v, 8, 6, style))
                .map_err(e)?
        };
        if let Some(l) = label.take() {
            s.label(l).legend(move |(x, yy)| {
                PathElement::new([(x, yy), (x + 20, yy)], col.stroke_width(3))
            });
        }
    }
    Ok(())
}

fn short(k: Kind) -> &'static str {
    match k {
        Kind::Fold => "F",
        Kind::PeriodDoubling => "PD",
        Kind::NeimarkSacker => "NS",
        Kind::Grazing => "G",
        Kind::End => "E",
    }
}

/// |μ1| against speed, every branch, the unit line.
pub fn multipliers(png: &Path, out: &Outcome, families: &[Family]) -> Result<()> {
    let m = |p: &super::continuation::Point| p.multipliers[0][0].hypot(p.multipliers[0][1]);
    let pts: Vec<(f64, f64)> = out
        .branches
        .iter()
        .flat_map(|b| b.points.iter().map(move |p| (p.rpm, m(p))))
        .filter(|p| p.1.is_finite())
        .collect();
    if pts.is_empty() {
        return Ok(());
    }
    let (x0, x1) = pts.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, p| {
        (a.0.min(p.0), a.1.max(p.0))
    });
    let y1 = pts.iter().map(|p| p.1).fold(1.2f64, f64::max).min(4.0);
    let root = BitMapBackend::new(png, (1400, 800)).into_drawing_area();
    root.fill(&WHITE).map_err(e)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "Leading Floquet multiplier |μ1| along the branches",
            ("sans-serif", 24),
        )
        .margin(14)
        // room for the last speed tick, which sits on the right edge
        .margin_right(40)
        .x_label_area_size(48)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, 0.0..y1)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_label_formatter(&|x| format!("{x:.0}"))
        .x_desc("pinion speed (rpm)")
        .y_desc("|μ1|")
        .label_style(("sans-serif", 16))
        .axis_desc_style(("sans-serif", 18))
        .draw()
        .map_err(e)?;
    chart
        .draw_series(DashedLineSeries::new(
            [(x0, 1.0), (x1, 1.0)],
            10,
            6,
            BLACK.stroke_width(1),
        ))
        .map_err(e)?;
    for (fi, f) in families.iter().enumerate() {
        let col = PALETTE[fi % PALETTE.len()];
        let mut label = (families.len() <= MAX_LEGEND).then(|| family_label(f));
        for b in out.branches.iter().filter(|b| b.family == fi) {
            branch_lines(&mut chart, b, &|p| m(p).min(y1), col, 2, &mut label)?;
        }
    }
    if families.len() > MAX_LEGEND {
        root.present().map_err(e)?;
        return Ok(());
    }
    legend_and_present(&mut chart, &root, 15)
}

/// The bifurcation set over the families' values of `axis` (its name and
/// each family's value): every event at its speed, the overlap shaded.
pub fn set(
    png: &Path,
    out: &Outcome,
    overlaps: &[Overlap],
    axis: (&str, &[f64]),
    log: bool,
) -> Result<()> {
    let (name, vals) = axis;
    let ev: Vec<(Kind, f64, f64)> = out
        .branches
        .iter()
        .flat_map(|b| {
            b.events
                .iter()
                .filter(|e| e.kind != Kind::End)
                .map(move |e| (e.kind, e.at.rpm, vals[b.family]))
        })
        .collect();
    let xs: Vec<f64> = out
        .branches
        .iter()
        .flat_map(|b| b.points.iter().map(|p| p.rpm))
        .collect();
    if xs.is_empty() || vals.is_empty() {
        return Ok(());
    }
    let (x0, x1) = xs.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, &x| {
        (a.0.min(x), a.1.max(x))
    });
    let (v0, v1) = vals
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |a, &x| {
            (a.0.min(x), a.1.max(x))
        });
    let tr = |v: f64| if log { v.log10() } else { v };
    let (y0, y1) = if v1 > v0 {
        (tr(v0), tr(v1))
    } else {
        (tr(v0) - 0.5, tr(v0) + 0.5)
    };
    let pad = 0.04 * (y1 - y0);
    let root = BitMapBackend::new(png, (1300, 900)).into_drawing_area();
    root.fill(&WHITE).map_err(e)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!("Bifurcation set over {name}: events and the overlap (shaded)"),
            ("sans-serif", 24),
        )
        .margin(14)
        // room for the last speed tick, which sits on the right edge
        .margin_right(40)
        .x_label_area_size(48)
        .y_label_area_size(90)
        .build_cartesian_2d(x0..x1, (y0 - pad)..(y1 + pad))
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_label_formatter(&|x| format!("{x:.0}"))
        .x_desc("pinion speed (rpm)")
        .y_desc({
            let unit = crate::config::param_spec(name)
                .map(|s| s.unit)
                .filter(|u| !u.is_empty())
                .map_or(String::new(), |u| format!(" ({u})"));
            if log {
                format!("log10 {name}{unit}")
            } else {
                format!("{name}{unit}")
            }
        })
        .label_style(("sans-serif", 16))
        .axis_desc_style(("sans-serif", 18))
        .draw()
        .map_err(e)?;
    // the overlap as a band per family, its height the spacing of values
    let mut sorted: Vec<f64> = vals.iter().map(|&v| tr(v)).collect();
    sorted.sort_by(f64::total_cmp);
    sorted.dedup();
    let half = if sorted.len() > 1 {
        0.5 * sorted
            .windows(2)
            .map(|w| w[1] - w[0])
            .fold(f64::INFINITY, f64::min)
    } else {
        pad
    };
    let shade = RGBColor(120, 160, 220).mix(0.35);
    for o in overlaps {
        let y = tr(vals[o.family]);
        chart
            .draw_series([Rectangle::new(
                [(o.from, y - half), (o.to, y + half)],
                shade.filled(),
            )])
            .map_err(e)?;
    }
    for kind in [
        Kind::Fold,
        Kind::PeriodDoubling,
        Kind::NeimarkSacker,
        Kind::Grazing,
    ] {
        let c = kind_colour(kind);
        let pts: Vec<(f64, f64)> = ev
            .iter()
            .filter(|x| x.0 == kind)
            .map(|x| (x.1, tr(x.2)))
            .collect();
        if pts.is_empty() {
            continue;
        }
        chart
            .draw_series(pts.into_iter().map(|p| Circle::new(p, 5, c.filled())))
            .map_err(e)?
            .label(kind.name())
            .legend(move |(x, y)| Circle::new((x + 10, y), 5, c.filled()));
    }
    legend_and_present(&mut chart, &root, 16)
}
