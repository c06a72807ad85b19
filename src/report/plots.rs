//! Sweep plots with plotters, written beside the CSV (PNG; SVG on request).
//!
//! - `<stem>_odte.png`, `<stem>_rdte.png`: ODTE and RDTE against speed, one
//!   colour per lane pair, the up branch solid with filled circles, the down
//!   branch dashed with open triangles (the paper's Figs. 6–10, 16–18). With
//!   more than 12 pairs an evenly spread subset of 8 is drawn (the title
//!   says so); the heatmaps show them all.
//! - When the pairs differ in viscosity (or film width) with at least three
//!   values: `<stem>_heatmap_<group>_<dir>.png`, ODTE over (speed, that
//!   axis) for each direction, and `<stem>_overlap_<group>.png`, the overlap
//!   range(s) and jump speeds against the axis. A group is one combination
//!   of everything else (model, the other scalars, film options).

use super::chart::{PALETTE, cell_map, e, nice_log_ticks, sig};
use super::jumps::JumpSummary;
use crate::config::{Direction, param_spec};
use crate::engine::{Row, Status};
use crate::schedule::Lane;
use anyhow::Result;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

const W: u32 = 1200;
const H: u32 = 760;
const MAX_LINE_PAIRS: usize = 12;
const SUBSET_PAIRS: usize = 8;

/// Which metric of a row a plot shows, in µm.
#[derive(Clone, Copy)]
enum Metric {
    Odte,
    Rdte,
}

impl Metric {
    fn get(self, r: &Row) -> Option<f64> {
        if r.status != Status::Ok {
            return None;
        }
        let v = match self {
            Metric::Odte => r.m.odte,
            Metric::Rdte => r.m.rdte,
        } * 1e6;
        v.is_finite().then_some(v)
    }
    fn name(self) -> &'static str {
        match self {
            Metric::Odte => "ODTE",
            Metric::Rdte => "RDTE",
        }
    }
    fn long(self) -> &'static str {
        match self {
            Metric::Odte => "ODTE, RMS of sample-to-sample DTE change (µm)",
            Metric::Rdte => "RDTE, RMS of DTE (µm)",
        }
    }
}

/// The scalar or option values that tell pairs apart.
pub(crate) fn describe(lane: &Lane, fields: &[&str]) -> String {
    let mut phys = lane.phys.clone();
    let mut parts = vec![];
    for f in fields {
        parts.push(match *f {
            "model" => lane.opt.model.name().to_string(),
            "viscosity" => format!("η={} Pa s", sig(lane.phys.viscosity)),
            "film_width" => format!("2a={} µm", sig(lane.phys.film_width * 1e6)),
            "film_in_contact" => {
                if lane.opt.film_in_contact {
                    "film in contact".into()
                } else {
                    "base".into()
                }
            }
            "films" => format!("films={:?}", lane.opt.films).to_lowercase(),
            k => {
                let spec = param_spec(k).expect("known key");
                let v = *(spec.field)(&mut phys);
                match k {
                    "backlash" => format!("2b={} µm", sig(v * 1e6)),
                    "torque" => format!("T={} N m", sig(v)),
                    "friction" => format!("μ={}", sig(v)),
                    _ => format!("{k}={} {}", sig(v), spec.unit),
                }
            }
        });
    }
    parts.join(", ")
}

/// Fields whose value differs between the pairs.
fn varying(lanes: &[Lane], jumps: &[JumpSummary], extra: &[&str]) -> Vec<&'static str> {
    let first = |j: &JumpSummary| &lanes[j.up.or(j.down).expect("a lane")];
    let mut out: Vec<&'static str> = vec![];
    let all: Vec<&'static str> = ["model", "viscosity", "film_width"]
        .into_iter()
        .chain(extra.iter().filter_map(|k| param_spec(k).map(|s| s.key)))
        .chain(["film_in_contact", "films"])
        .collect();
    for f in all {
        let d: Vec<String> = jumps.iter().map(|j| describe(first(j), &[f])).collect();
        if d.iter().any(|x| *x != d[0]) {
            out.push(f);
        }
    }
    out
}

fn stem(csv: &Path) -> String {
    csv.file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_else(|| "sweep".into())
}

fn slug(s: &str) -> String {
    let mut o = String::new();
    for c in s.chars() {
        if c.is_ascii_alphanumeric() || c == '.' {
            o.push(c);
        } else if !o.ends_with('_') {
            o.push('_');
        }
    }
    o.trim_matches('_').to_string()
}

/// One pair's label, up branch and down branch as (speed, value) points.
type Series = (String, Vec<(f64, f64)>, Vec<(f64, f64)>);

/// A line plot's data: per pair, label and the two branches (ascending).
struct Lines {
    title: String,
    metric: Metric,
    series: Vec<Series>,
}

fn branch(lane: &Lane, rows: &[Row], m: Metric) -> Vec<(f64, f64)> {
    let mut v: Vec<(f64, f64)> = lane
        .speeds
        .iter()
        .zip(rows)
        .filter_map(|(&s, r)| m.get(r).map(|y| (s, y)))
        .collect();
    v.sort_by(|a, b| a.0.total_cmp(&b.0));
    v
}

fn draw_lines<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, d: &Lines) -> Result<()> {
    root.fill(&WHITE).map_err(e)?;
    let pts = d.series.iter().flat_map(|s| s.1.iter().chain(s.2.iter()));
    let (mut x0, mut x1, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, 0.0f64);
    for &(x, y) in pts {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y1 = y1.max(y);
    }
    if !x0.is_finite() {
        x0 = 0.0;
        x1 = 1.0;
    }
    if x1 <= x0 {
        x1 = x0 + 1.0;
    }
    let y1 = if y1 > 0.0 { y1 * 1.08 } else { 1.0 };
    let mut chart = ChartBuilder::on(root)
        .caption(&d.title, ("sans-serif", 26))
        .margin(16)
        .x_label_area_size(56)
        .y_label_area_size(80)
        .build_cartesian_2d(x0..x1, 0.0..y1)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc("pinion speed (rpm)")
        .y_desc(d.metric.long())
        .label_style(("sans-serif", 18))
        .axis_desc_style(("sans-serif", 20))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(e)?;
    for (i, (label, up, down)) in d.series.iter().enumerate() {
        let c = PALETTE[i % PALETTE.len()];
        if !up.is_empty() {
            chart
                .draw_series(LineSeries::new(up.iter().copied(), c.stroke_width(2)))
                .map_err(e)?
                .label(format!("{label} — up"))
                .legend(move |(x, y)| {
                    EmptyElement::at((x, y))
                        + PathElement::new(vec![(-2, 0), (22, 0)], c.stroke_width(2))
                        + Circle::new((10, 0), 4, c.filled())
                });
            chart
                .draw_series(up.iter().map(|&p| Circle::new(p, 3, c.filled())))
                .map_err(e)?;
        }
        if !down.is_empty() {
            chart
                .draw_series(DashedLineSeries::new(
                    down.iter().copied(),
                    8,
                    5,
                    c.stroke_width(2),
                ))
                .map_err(e)?
                .label(format!("{label} — down"))
                .legend(move |(x, y)| {
                    EmptyElement::at((x, y))
                        + PathElement::new(vec![(-2, 0), (6, 0)], c.stroke_width(2))
                        + PathElement::new(vec![(14, 0), (22, 0)], c.stroke_width(2))
                        + TriangleMarker::new((10, 0), 5, c.stroke_width(1))
                });
            chart
                .draw_series(
                    down.iter()
                        .map(|&p| TriangleMarker::new(p, 5, c.stroke_width(1))),
                )
                .map_err(e)?;
        }
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 16))
        .draw()
        .map_err(e)?;
    root.present().map_err(e)?;
    Ok(())
}

/// A heatmap: ODTE over (speed, axis value) for one direction of one group.
struct Heat {
    title: String,
    axis_label: String,
    /// ascending speeds, ascending axis values, z[axis][speed] in µm
    speeds: Vec<f64>,
    values: Vec<f64>,
    z: Vec<Vec<f64>>,
    log_y: bool,
}

fn draw_heat<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, d: &Heat) -> Result<()> {
    root.fill(&WHITE).map_err(e)?;
    let (main, bar) = root.split_horizontally(W - 150);
    let zs: Vec<f64> =
        d.z.iter()
            .flatten()
            .copied()
            .filter(|z| z.is_finite() && *z > 0.0)
            .collect();
    let zmin = zs.iter().copied().fold(f64::INFINITY, f64::min);
    let zmax = zs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let (zmin, zmax) = if zmin.is_finite() && zmax > zmin {
        (zmin, zmax)
    } else {
        (0.1, 10.0)
    };
    // log colour scale: ODTE spans an order of magnitude between branches
    let colour = |z: f64| -> RGBColor {
        if !(z.is_finite() && z > 0.0) {
            return RGBColor(255, 255, 255);
        }
        let h = ((z.ln() - zmin.ln()) / (zmax.ln() - zmin.ln())).clamp(0.0, 1.0);
        ViridisRGB.get_color(h as f32)
    };
    cell_map(
        &main,
        &d.title,
        24,
        &d.axis_label,
        &d.speeds,
        &d.values,
        d.log_y,
        &|j, k| colour(d.z[j][k]),
    )?;
    // colour bar, with ticks at round values even within one decade
    let mut cb = ChartBuilder::on(&bar)
        .margin_top(60)
        .margin_bottom(72)
        .margin_right(10)
        .y_label_area_size(70)
        .caption("ODTE (µm)", ("sans-serif", 18))
        .build_cartesian_2d(
            0.0..1.0,
            (zmin..zmax)
                .log_scale()
                .with_key_points(nice_log_ticks(zmin, zmax)),
        )
        .map_err(e)?;
    cb.configure_mesh()
        .disable_x_mesh()
        .disable_x_axis()
        .disable_y_mesh()
        .y_label_formatter(&|v| sig(*v))
        .label_style(("sans-serif", 16))
        .draw()
        .map_err(e)?;
    let n = 100;
    cb.draw_series((0..n).map(|i| {
        let a = (zmin.ln() + (zmax.ln() - zmin.ln()) * i as f64 / n as f64).exp();
        let b = (zmin.ln() + (zmax.ln() - zmin.ln()) * (i + 1) as f64 / n as f64).exp();
        Rectangle::new([(0.0, a), (1.0, b)], colour((a * b).sqrt()).filled())
    }))
    .map_err(e)?;
    root.present().map_err(e)?;
    Ok(())
}

/// Overlap ranges and jump speeds against the swept axis for one group.
struct Over {
    title: String,
    axis_label: String,
    log_x: bool,
    /// (axis value, summary)
    pts: Vec<(f64, JumpSummary)>,
    /// the sweep's speed range, for the y axis
    speeds: (f64, f64),
}

fn draw_over<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, d: &Over) -> Result<()> {
    root.fill(&WHITE).map_err(e)?;
    let xs: Vec<f64> = d.pts.iter().map(|p| p.0).collect();
    let (mut x0, mut x1) = (
        xs.iter().copied().fold(f64::INFINITY, f64::min),
        xs.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    );
    if d.log_x {
        x0 /= 1.15;
        x1 *= 1.15;
    } else {
        let p = (x1 - x0).max(x0.abs() * 0.1).max(1e-12) * 0.05;
        x0 -= p;
        x1 += p;
    }
    let (y0, y1) = (d.speeds.0 * 0.97, d.speeds.1 * 1.03);
    let blue = PALETTE[0];
    let orange = PALETTE[3];
    let red = PALETTE[1];
    let green = PALETTE[2];
    macro_rules! body {
        ($chart:expr) => {{
            let mut chart = $chart;
            chart
                .configure_mesh()
                .x_desc(d.axis_label.as_str())
                .y_desc("pinion speed (rpm)")
                .label_style(("sans-serif", 18))
                .axis_desc_style(("sans-serif", 20))
                .light_line_style(RGBColor(235, 235, 235))
                .draw()
                .map_err(e)?;
            let seg = |get: fn(&JumpSummary) -> &super::jumps::Region| {
                d.pts
                    .iter()
                    .filter_map(move |(x, j)| {
                        let r = get(j);
                        r.overlap.map(|_| {
                            PathElement::new(
                                vec![(*x, r.overlap_from_rpm), (*x, r.overlap_to_rpm)],
                                ShapeStyle::from(&blue).stroke_width(6),
                            )
                        })
                    })
                    .collect::<Vec<_>>()
            };
            chart
                .draw_series(seg(|j| &j.primary))
                .map_err(e)?
                .label("overlap range, primary region")
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x - 2, y), (x + 22, y)], blue.stroke_width(6))
                });
            let sec: Vec<_> = d
                .pts
                .iter()
                .filter_map(|(x, j)| {
                    j.second.overlap.map(|_| {
                        PathElement::new(
                            vec![
                                (*x, j.second.overlap_from_rpm),
                                (*x, j.second.overlap_to_rpm),
                            ],
                            orange.stroke_width(6),
                        )
                    })
                })
                .collect();
            chart
                .draw_series(sec)
                .map_err(e)?
                .label("overlap range, second region")
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x - 2, y), (x + 22, y)], orange.stroke_width(6))
                });
            let up: Vec<_> = d
                .pts
                .iter()
                .flat_map(|(x, j)| {
                    [j.primary.jump_up, j.second.jump_up]
                        .into_iter()
                        .flatten()
                        .map(move |(s, _)| TriangleMarker::new((*x, s), 7, red.filled()))
                })
                .collect();
            chart
                .draw_series(up)
                .map_err(e)?
                .label("jump-up speed (up branch)")
                .legend(move |(x, y)| TriangleMarker::new((x + 10, y), 7, red.filled()));
            let down: Vec<_> = d
                .pts
                .iter()
                .flat_map(|(x, j)| {
                    [j.primary.jump_down, j.second.jump_down]
                        .into_iter()
                        .flatten()
                        .map(move |(s, _)| Cross::new((*x, s), 6, green.stroke_width(3)))
                })
                .collect();
            chart
                .draw_series(down)
                .map_err(e)?
                .label("jump-down speed (down branch)")
                .legend(move |(x, y)| Cross::new((x + 10, y), 6, green.stroke_width(3)));
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperRight)
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font(("sans-serif", 16))
                .draw()
                .map_err(e)?;
        }};
    }
    let mut b = ChartBuilder::on(root);
    b.caption(&d.title, ("sans-serif", 24))
        .margin(16)
        .x_label_area_size(56)
        .y_label_area_size(80);
    if d.log_x {
        body!(
            b.build_cartesian_2d((x0..x1).log_scale(), y0..y1)
                .map_err(e)?
        );
    } else {
        body!(b.build_cartesian_2d(x0..x1, y0..y1).map_err(e)?);
    }
    root.present().map_err(e)?;
    Ok(())
}

macro_rules! emit {
    ($out:expr, $path:expr, $svg:expr, $f:ident, $d:expr) => {{
        let png = $path.with_extension("png");
        {
            let root = BitMapBackend::new(&png, (W, H)).into_drawing_area();
            $f(&root, $d)?;
        }
        $out.push(png);
        if $svg {
            let svg = $path.with_extension("svg");
            {
                let root = SVGBackend::new(&svg, (W, H)).into_drawing_area();
                $f(&root, $d)?;
            }
            $out.push(svg);
        }
    }};
}

/// `grid --plot`: on a grid with two axes of more than one value, speed and
/// a scalar, the map of the period (`<stem>_period.png`) and, with the
/// Lyapunov shadow, the chaos map (`<stem>_lyapunov.png`).
pub fn grid_plots(
    csv: &Path,
    cfg: &crate::config::Config,
    axes: &[crate::config::Axis],
    lanes: &[Lane],
    rows: &[Vec<Row>],
    census: Option<&[super::census::PointCensus]>,
) -> Result<Vec<PathBuf>> {
    use crate::config::{AxisKey, AxisValues};
    let multi: Vec<&crate::config::Axis> = axes.iter().filter(|a| a.values.len() > 1).collect();
    let other = match multi.as_slice() {
        [a, b] if a.key == AxisKey::Speed => b,
        [a, b] if b.key == AxisKey::Speed => a,
        _ => {
            eprintln!(
                "plot: the period map needs a grid over speed and one scalar axis; none drawn"
            );
            return Ok(vec![]);
        }
    };
    let (AxisKey::Param(key), AxisValues::Numbers(_)) = (&other.key, &other.values) else {
        eprintln!("plot: the period map needs a scalar second axis (not the model); none drawn");
        return Ok(vec![]);
    };
    let diag = &cfg.sim.diag;
    if diag.poincare_points == 0 && !diag.lyapunov && census.is_none() {
        eprintln!(
            "plot: [diagnostics] poincare_points = 0 and no lyapunov: no period or exponent to map"
        );
        return Ok(vec![]);
    }
    let spec = param_spec(key).expect("a parameter axis");
    let value = |l: &Lane| *(spec.field)(&mut l.phys.clone());
    let mut speeds: Vec<f64> = lanes.iter().map(|l| l.speeds[0]).collect();
    let mut values: Vec<f64> = lanes.iter().map(value).collect();
    for v in [&mut speeds, &mut values] {
        v.sort_by(f64::total_cmp);
        v.dedup();
    }
    let mut period = vec![vec![None; speeds.len()]; values.len()];
    let mut exponent = vec![vec![None; speeds.len()]; values.len()];
    let mut count = vec![vec![None; speeds.len()]; values.len()];
    // one row per point: with a census its largest basin's representative
    let points: Vec<(usize, usize, Option<u32>)> = match census {
        Some(c) => c
            .iter()
            .map(|p| {
                (
                    p.first,
                    p.first + p.attractors[0][0],
                    Some(p.attractors.len() as u32),
                )
            })
            .collect(),
        None => (0..lanes.len()).map(|i| (i, i, None)).collect(),
    };
    for (li, ri, n) in points {
        let l = &lanes[li];
        let r = &rows[ri];
        let k = speeds
            .iter()
            .position(|&s| s == l.speeds[0])
            .expect("a speed");
        let j = values.iter().position(|&v| v == value(l)).expect("a value");
        let ok = r[0].status == Status::Ok;
        period[j][k] = ok.then_some(r[0].diag.period);
        exponent[j][k] = if ok { r[0].diag.lyapunov } else { None };
        count[j][k] = n;
    }
    let basin = if census.is_some() {
        ", largest basin"
    } else {
        ""
    };
    let log_y = values[0] > 0.0 && values[values.len() - 1] / values[0] > 8.0;
    let y_label = format!("{} ({})", spec.help, spec.unit);
    let mut out = vec![];
    if census.is_some() {
        let path = csv.with_file_name(format!("{}_attractors.png", stem(csv)));
        super::dynamics_plots::attractor_map(
            &path,
            &super::dynamics_plots::CountMap {
                title: format!(
                    "Coexisting attractors ({} starts a point, {} stepping) — {}",
                    cfg.starts.count,
                    cfg.sim.stepping.name(),
                    describe(&lanes[0], &["model"])
                ),
                y_label: y_label.clone(),
                speeds: speeds.clone(),
                values: values.clone(),
                log_y,
                cells: count,
            },
        )?;
        out.push(path);
    }
    if diag.poincare_points > 0 {
        let path = csv.with_file_name(format!("{}_period.png", stem(csv)));
        super::dynamics_plots::period_map(
            &path,
            &super::dynamics_plots::PeriodMap {
                title: format!(
                    "Period of the motion (Poincaré section, {} stepping{basin}) — {}",
                    cfg.sim.stepping.name(),
                    describe(&lanes[0], &["model"])
                ),
                y_label: y_label.clone(),
                speeds: speeds.clone(),
                values: values.clone(),
                log_y,
                cells: period,
            },
        )?;
        out.push(path);
    }
    if diag.lyapunov {
        let path = csv.with_file_name(format!("{}_lyapunov.png", stem(csv)));
        super::dynamics_plots::chaos_map(
            &path,
            &super::dynamics_plots::ChaosMap {
                title: format!(
                    "Largest Lyapunov exponent ({} stepping{basin}; > 0: chaotic) — {}",
                    cfg.sim.stepping.name(),
                    describe(&lanes[0], &["model"])
                ),
                y_label,
                speeds,
                values,
                log_y,
                cells: exponent,
            },
        )?;
        out.push(path);
    }
    Ok(out)
}

pub fn sweep_plots(
    csv: &Path,
    cfg: &crate::config::Config,
    lanes: &[Lane],
    rows: &[Vec<Row>],
    jumps: &[JumpSummary],
    extra: &[&str],
    svg: bool,
) -> Result<Vec<PathBuf>> {
    let mut out = vec![];
    if jumps.is_empty() {
        return Ok(out);
    }
    let dir = csv.parent().map(Path::to_path_buf).unwrap_or_default();
    let st = stem(csv);
    let lane_of = |j: &JumpSummary| &lanes[j.up.or(j.down).expect("a lane")];
    let vary = varying(lanes, jumps, extra);
    let common: Vec<&str> = ["model", "viscosity", "film_width"]
        .into_iter()
        .filter(|f| !vary.contains(f))
        .collect();
    let common_text = describe(lane_of(&jumps[0]), &common);
    let fic = if lane_of(&jumps[0]).opt.film_in_contact && !vary.contains(&"film_in_contact") {
        ", film in contact"
    } else {
        ""
    };

    // line plots
    let chosen: Vec<usize> = if jumps.len() > MAX_LINE_PAIRS {
        (0..SUBSET_PAIRS)
            .map(|i| i * (jumps.len() - 1) / (SUBSET_PAIRS - 1))
            .collect()
    } else {
        (0..jumps.len()).collect()
    };
    for m in [Metric::Odte, Metric::Rdte] {
        let series = chosen
            .iter()
            .map(|&i| {
                let j = &jumps[i];
                let label = if vary.is_empty() {
                    lane_of(j).opt.model.name().to_string()
                } else {
                    describe(lane_of(j), &vary)
                };
                let up =
                    j.up.map(|u| branch(&lanes[u], &rows[u], m))
                        .unwrap_or_default();
                let down = j
                    .down
                    .map(|u| branch(&lanes[u], &rows[u], m))
                    .unwrap_or_default();
                (label, up, down)
            })
            .collect();
        let subset = if chosen.len() < jumps.len() {
            format!(" ({} of {} lane pairs)", chosen.len(), jumps.len())
        } else {
            String::new()
        };
        let d = Lines {
            title: format!(
                "{} vs speed, up/down sweeps — {common_text}{fic}{subset}",
                m.name()
            ),
            metric: m,
            series,
        };
        let p = dir.join(format!("{st}_{}", m.name().to_lowercase()));
        emit!(out, p, svg, draw_lines, &d);
    }

    // the motion's diagnostics: bifurcation diagram and order plot, the
    // same (at most SUBSET_PAIRS) pairs as the line plots, a panel each
    let diag = &cfg.sim.diag;
    let subset = if chosen.len() < jumps.len() {
        format!(" ({} of {} lane pairs)", chosen.len(), jumps.len())
    } else {
        String::new()
    };
    let pairs: Vec<super::dynamics_plots::Pair> = chosen
        .iter()
        .take(SUBSET_PAIRS)
        .map(|&i| {
            let j = &jumps[i];
            let label = if vary.is_empty() {
                lane_of(j).opt.model.name().to_string()
            } else {
                describe(lane_of(j), &vary)
            };
            let sections = |li: Option<usize>| -> Vec<(f64, f64)> {
                let Some(li) = li else { return vec![] };
                let st = lanes[li].phys.derived().dte_static;
                lanes[li]
                    .speeds
                    .iter()
                    .zip(&rows[li])
                    .filter(|(_, r)| r.status == Status::Ok)
                    .flat_map(|(&sp, r)| {
                        r.diag.sections.iter().map(move |x| (sp, (st + x[0]) * 1e6))
                    })
                    .collect()
            };
            let line = |li: Option<usize>, f: &dyn Fn(&Row) -> Option<f64>| -> Vec<(f64, f64)> {
                let Some(li) = li else { return vec![] };
                let mut v: Vec<(f64, f64)> = lanes[li]
                    .speeds
                    .iter()
                    .zip(&rows[li])
                    .filter(|(_, r)| r.status == Status::Ok)
                    .filter_map(|(&sp, r)| f(r).map(|y| (sp, y)))
                    .collect();
                v.sort_by(|a, b| a.0.total_cmp(&b.0));
                v
            };
            let odte = |r: &Row| Some(r.m.odte * 1e6);
            let lyap = |r: &Row| r.diag.lyapunov;
            let order = |li: Option<usize>, k: usize| line(li, &|r| Some(r.diag.amps[k] * 1e6));
            let orbits = |li: Option<usize>| -> Vec<super::dynamics_plots::OrbitMark> {
                let Some(li) = li else { return vec![] };
                lanes[li]
                    .speeds
                    .iter()
                    .zip(&rows[li])
                    .filter(|(_, r)| r.status == Status::Ok)
                    .filter_map(|(&sp, r)| {
                        let o = r.diag.orbit.filter(|o| o.converged)?;
                        Some(super::dynamics_plots::OrbitMark {
                            speed: sp,
                            dte: o.dte * 1e6,
                            stable: o.leading() < 1.0,
                            multipliers: o.multipliers,
                        })
                    })
                    .collect()
            };
            super::dynamics_plots::Pair {
                label,
                up: sections(j.up),
                down: sections(j.down),
                odte: (line(j.up, &odte), line(j.down, &odte)),
                lyapunov: (line(j.up, &lyap), line(j.down, &lyap)),
                orbits: [orbits(j.up), orbits(j.down)].concat(),
                orders: diag
                    .harmonics
                    .iter()
                    .enumerate()
                    .map(|(k, h)| {
                        (
                            crate::observe::order_name(*h),
                            order(j.up, k),
                            order(j.down, k),
                        )
                    })
                    .collect(),
            }
        })
        .collect();
    if diag.poincare_points > 0 && pairs.iter().any(|p| !p.up.is_empty() || !p.down.is_empty()) {
        let p = dir.join(format!("{st}_bifurcation.png"));
        super::dynamics_plots::bifurcation(
            &p,
            &format!(
                "Bifurcation diagram: DTE at the last {} cycle starts of each speed, {} stepping — {common_text}{fic}{subset}",
                diag.poincare_points,
                cfg.sim.stepping.name()
            ),
            &pairs,
        )?;
        out.push(p);
    }
    if diag.orbits && pairs.iter().any(|p| !p.orbits.is_empty()) {
        let p = dir.join(format!("{st}_multipliers.png"));
        super::dynamics_plots::multipliers(
            &p,
            &format!(
                "Floquet multipliers of the refined periodic orbits (inside the unit circle: stable), both branches — {common_text}{fic}{subset}"
            ),
            &pairs,
        )?;
        out.push(p);
    }
    if diag.lyapunov {
        let p = dir.join(format!("{st}_lyapunov.png"));
        super::dynamics_plots::exponent(
            &p,
            &format!(
                "ODTE and the largest Lyapunov exponent (> 0: chaotic), {} stepping — {common_text}{fic}{subset}",
                cfg.sim.stepping.name()
            ),
            &pairs,
        )?;
        out.push(p);
    }
    if !diag.harmonics.is_empty() {
        let p = dir.join(format!("{st}_orders.png"));
        super::dynamics_plots::orders(
            &p,
            &format!(
                "Mesh-order amplitudes of DTE, {} stepping — {common_text}{fic}{subset}",
                cfg.sim.stepping.name()
            ),
            &pairs,
        )?;
        out.push(p);
    }

    // heatmaps and overlap plots over viscosity / film width
    for axis in ["viscosity", "film_width"] {
        if !vary.contains(&axis) {
            continue;
        }
        let rest: Vec<&str> = vary.iter().copied().filter(|f| *f != axis).collect();
        let mut groups: Vec<(String, Vec<usize>)> = vec![];
        for (i, j) in jumps.iter().enumerate() {
            let g = describe(lane_of(j), &rest);
            match groups.iter_mut().find(|x| x.0 == g) {
                Some(x) => x.1.push(i),
                None => groups.push((g, vec![i])),
            }
        }
        let value = |j: &JumpSummary| match axis {
            "viscosity" => lane_of(j).phys.viscosity,
            _ => lane_of(j).phys.film_width * 1e6,
        };
        let axis_label = match axis {
            "viscosity" => "viscosity η (Pa s)",
            _ => "film width 2a (µm)",
        };
        for (g, idx) in groups {
            let mut idx = idx;
            idx.sort_by(|a, b| value(&jumps[*a]).total_cmp(&value(&jumps[*b])));
            let values: Vec<f64> = idx.iter().map(|&i| value(&jumps[i])).collect();
            if values.len() < 2 {
                continue;
            }
            let log = values[0] > 0.0 && values[values.len() - 1] / values[0] > 8.0;
            let gname = if g.is_empty() {
                common_text.clone()
            } else {
                format!("{g}, {common_text}")
            };
            let gslug = if g.is_empty() {
                String::new()
            } else {
                format!("_{}", slug(&g))
            };
            let speeds = jumps[idx[0]].speeds.clone();
            if values.len() >= 3 && idx.iter().all(|&i| jumps[i].speeds == speeds) {
                for (dir_name, d) in [("up", Direction::Up), ("down", Direction::Down)] {
                    let z: Vec<Vec<f64>> = idx
                        .iter()
                        .map(|&i| {
                            let j = &jumps[i];
                            let v = if d == Direction::Up {
                                &j.odte_up
                            } else {
                                &j.odte_down
                            };
                            v.iter().map(|x| x * 1e6).collect()
                        })
                        .collect();
                    if z.iter().flatten().all(|x| !x.is_finite()) {
                        continue;
                    }
                    let h = Heat {
                        title: format!(
                            "ODTE, {dir_name} sweep ({}) — {gname}{fic}",
                            if d == Direction::Up {
                                "speed rising"
                            } else {
                                "speed falling"
                            }
                        ),
                        axis_label: axis_label.into(),
                        speeds: speeds.clone(),
                        values: values.clone(),
                        z,
                        log_y: log,
                    };
                    let p = dir.join(format!("{st}_heatmap_{axis}{gslug}_{dir_name}"));
                    emit!(out, p, svg, draw_heat, &h);
                }
                if cfg.sim.diag.lyapunov {
                    for (dir_name, d) in [("up", Direction::Up), ("down", Direction::Down)] {
                        // the exponent of each lane at each speed, by speed
                        let z: Vec<Vec<Option<f64>>> = idx
                            .iter()
                            .map(|&i| {
                                let j = &jumps[i];
                                let li = if d == Direction::Up { j.up } else { j.down };
                                speeds
                                    .iter()
                                    .map(|&sp| {
                                        let li = li?;
                                        let k = lanes[li].speeds.iter().position(|&x| x == sp)?;
                                        let r = &rows[li][k];
                                        if r.status == Status::Ok {
                                            r.diag.lyapunov
                                        } else {
                                            None
                                        }
                                    })
                                    .collect()
                            })
                            .collect();
                        let p = dir.join(format!("{st}_lyapunov_{axis}{gslug}_{dir_name}.png"));
                        super::dynamics_plots::chaos_map(
                            &p,
                            &super::dynamics_plots::ChaosMap {
                                title: format!(
                                    "Largest Lyapunov exponent, {dir_name} sweep ({} stepping; > 0: chaotic) — {gname}{fic}",
                                    cfg.sim.stepping.name()
                                ),
                                y_label: axis_label.into(),
                                speeds: speeds.clone(),
                                values: values.clone(),
                                log_y: log,
                                cells: z,
                            },
                        )?;
                        out.push(p);
                    }
                }
            }
            let o = Over {
                title: format!(
                    "Overlap range and jump speeds vs {} — {gname}{fic}",
                    if axis == "viscosity" {
                        "viscosity"
                    } else {
                        "film width"
                    }
                ),
                axis_label: axis_label.into(),
                log_x: log,
                pts: idx
                    .iter()
                    .map(|&i| (value(&jumps[i]), jumps[i].clone()))
                    .collect(),
                speeds: (speeds[0], speeds[speeds.len() - 1]),
            };
            let p = dir.join(format!("{st}_overlap_{axis}{gslug}"));
            emit!(out, p, svg, draw_over, &o);
        }
    }
    Ok(out)
}
