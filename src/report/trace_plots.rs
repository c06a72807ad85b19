//! Plots of `trace` (plotters, PNG): DTE and pinion torque against time with
//! the models overlaid (paper Figs. 13–14), film thickness and F_hn against
//! time (Fig. 12), and the phase plane DTE rate against DTE (Fig. 15). The
//! backlash boundaries ±b are drawn on the DTE and phase-plane plots
//! wherever they fall inside the plotted range (+b always does).

use super::trace_rows::{Branch, Plan, Trace, TraceRow};
use crate::model::Model;
use anyhow::{Result, anyhow};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// File suffixes of the four plots, beside the CSV (`trace.csv` ->
/// `trace_dte.png`, ...).
pub const SUFFIXES: [&str; 4] = ["_dte.png", "_torque.png", "_film_fhn.png", "_phase.png"];

pub fn paths(csv: &Path) -> Vec<PathBuf> {
    SUFFIXES.iter().map(|s| super::sibling(csv, s)).collect()
}

const W: u32 = 1200;
const H: u32 = 720;

fn color(m: Model) -> RGBColor {
    match m {
        Model::DNF => RGBColor(31, 119, 180),
        Model::DWF => RGBColor(255, 127, 14),
        Model::MNF => RGBColor(44, 160, 44),
        Model::MWF => RGBColor(214, 39, 40),
    }
}

const BOUNDARY: RGBColor = RGBColor(90, 90, 90);

fn e<E: std::fmt::Debug>(x: E) -> anyhow::Error {
    anyhow!("plot: {x:?}")
}

fn subtitle(plan: &Plan) -> String {
    match plan.branch {
        Some(b) => format!(
            "{} rpm, {} branch ({} of the sweep)",
            plan.speed,
            b.name(),
            if b == Branch::Down {
                "upper branch"
            } else {
                "lower branch"
            }
        ),
        None => format!("{} rpm, from static equilibrium", plan.speed),
    }
}

/// (lo, hi) of the values, padded by 5% (and at least `min_pad`).
fn range(vals: impl Iterator<Item = f64>, min_pad: f64) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in vals.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    let pad = (0.05 * (hi - lo)).max(min_pad);
    (lo - pad, hi + pad)
}

fn t_range(traces: &[Trace]) -> (f64, f64) {
    let t0 = traces
        .iter()
        .filter_map(|t| t.rows.first())
        .map(|r| r.t)
        .fold(f64::INFINITY, f64::min);
    let t1 = traces
        .iter()
        .filter_map(|t| t.rows.last())
        .map(|r| r.t)
        .fold(f64::NEG_INFINITY, f64::max);
    if t0.is_finite() && t1 > t0 {
        (t0 * 1e3, t1 * 1e3)
    } else {
        (0.0, 1.0)
    }
}

/// A line over time per model: `y` of each row.
fn time_chart(
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    traces: &[&Trace],
    (title, y_desc): (&str, &str),
    y: &dyn Fn(&TraceRow) -> f64,
    extra_y: &[f64],
    hlines: &[(f64, String)],
    t: (f64, f64),
) -> Result<()> {
    let (mut lo, mut hi) = range(
        traces
            .iter()
            .flat_map(|tr| tr.rows.iter().map(y))
            .chain(extra_y.iter().copied()),
        1e-12,
    );
    for (v, _) in hlines {
        if *v < lo || *v > hi {
            // boundaries outside the data are only drawn if forced into range
            continue;
        }
        lo = lo.min(*v);
        hi = hi.max(*v);
    }
    // headroom for the legend (upper right) above the data
    hi += 0.25 * (hi - lo);
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 24))
        .margin(12)
        .x_label_area_size(48)
        .y_label_area_size(80)
        .build_cartesian_2d(t.0..t.1, lo..hi)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc("time after the discard (ms)")
        .y_desc(y_desc)
        .label_style(("sans-serif", 16))
        .axis_desc_style(("sans-serif", 18))
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(e)?;
    for (v, label) in hlines {
        if *v >= lo && *v <= hi {
            chart
                .draw_series(DashedLineSeries::new(
                    [(t.0, *v), (t.1, *v)],
                    10,
                    6,
                    BOUNDARY.stroke_width(2),
                ))
                .map_err(e)?
                .label(label.clone())
                .legend(|(x, y)| PathElement::new([(x, y), (x + 24, y)], BOUNDARY.stroke_width(2)));
        }
    }
    for tr in traces {
        let c = color(tr.model);
        chart
            .draw_series(LineSeries::new(
                tr.rows.iter().map(|r| (r.t * 1e3, y(r))),
                c.stroke_width(2),
            ))
            .map_err(e)?
            .label(tr.model.name())
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 24, y)], c.stroke_width(3)));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .label_font(("sans-serif", 16))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(e)?;
    Ok(())
}

/// Writes the four plots beside `csv` and returns their paths.
pub fn trace_plots(
    csv: &Path,
    traces: &[Trace],
    b: f64,
    torque: f64,
    plan: &Plan,
) -> Result<Vec<PathBuf>> {
    let files = paths(csv);
    let all: Vec<&Trace> = traces.iter().collect();
    let t = t_range(traces);
    let sub = subtitle(plan);
    let bounds_um = |lo_data: f64| {
        let mut v = vec![(
            b * 1e6,
            format!("+b = {:.0} µm (drive flank touches above)", b * 1e6),
        )];
        if lo_data < 0.0 {
            v.push((
                -b * 1e6,
                format!("-b = {:.0} µm (back flank touches below)", -b * 1e6),
            ));
        }
        v
    };
    let dte_lo = traces
        .iter()
        .flat_map(|t| t.rows.iter().map(|r| r.dte))
        .fold(f64::INFINITY, f64::min);

    // 1. DTE against time (Figs. 13a, 14a)
    {
        let root = BitMapBackend::new(&files[0], (W, H)).into_drawing_area();
        root.fill(&WHITE).map_err(e)?;
        time_chart(
            &root,
            &all,
            (&format!("Dynamic transmission error, {sub}"), "DTE (µm)"),
            &|r| r.dte * 1e6,
            &[b * 1e6],
            &bounds_um(dte_lo),
            t,
        )?;
        root.present().map_err(e)?;
    }
    // 2. pinion mesh torque against time (Figs. 13b, 14b)
    {
        let root = BitMapBackend::new(&files[1], (W, H)).into_drawing_area();
        root.fill(&WHITE).map_err(e)?;
        time_chart(
            &root,
            &all,
            (
                &format!("Pinion mesh torque T_mp = r_p F_n - T_fp, {sub}"),
                "T_mp (N m)",
            ),
            &|r| r.forces.t_mp,
            &[0.0],
            &[(torque, format!("input torque T_d = {torque} N m"))],
            t,
        )?;
        root.present().map_err(e)?;
    }
    // 3. film thickness and F_hn against time (Fig. 12)
    {
        let root = BitMapBackend::new(&files[2], (W, H + 360)).into_drawing_area();
        root.fill(&WHITE).map_err(e)?;
        let (top, bottom) = root.split_vertically((H + 360) / 2);
        time_chart(
            &top,
            &all,
            (
                &format!("Drive-flank gap x = b - DTE (film thickness; < 0: in contact), {sub}"),
                "x (µm)",
            ),
            &|r| r.film * 1e6,
            &[0.0],
            &[(0.0, "x = 0 (flanks touch)".into())],
            t,
        )?;
        let film: Vec<&Trace> = traces.iter().filter(|t| t.model.has_film()).collect();
        let (shown, note) = if film.is_empty() {
            (all.clone(), " (no film model traced: all zero)")
        } else {
            (film, "")
        };
        time_chart(
            &bottom,
            &shown,
            (
                &format!("Hydrodynamic normal force F_hn (squeeze + entraining){note}"),
                "F_hn (N)",
            ),
            &|r| r.forces.f_hn,
            &[0.0],
            &[],
            t,
        )?;
        root.present().map_err(e)?;
    }
    // 4. phase plane (Fig. 15)
    {
        let root = BitMapBackend::new(&files[3], (W, H + 80)).into_drawing_area();
        root.fill(&WHITE).map_err(e)?;
        let (mut xlo, mut xhi) = range(
            traces
                .iter()
                .flat_map(|t| t.rows.iter().map(|r| r.dte * 1e6)),
            1e-6,
        );
        xlo = xlo.min(b * 1e6 - 0.5);
        xhi = xhi.max(b * 1e6 + 0.5);
        let (ylo, mut yhi) = range(
            traces
                .iter()
                .flat_map(|t| t.rows.iter().map(|r| r.dte_rate)),
            1e-9,
        );
        // headroom for the legend (upper left) above the loci
        yhi += 0.2 * (yhi - ylo);
        let mut chart = ChartBuilder::on(&root)
            .caption(format!("Phase plane, {sub}"), ("sans-serif", 24))
            .margin(12)
            .x_label_area_size(48)
            .y_label_area_size(80)
            .build_cartesian_2d(xlo..xhi, ylo..yhi)
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc("DTE (µm)")
            .y_desc("DTE rate (m/s)")
            .label_style(("sans-serif", 16))
            .axis_desc_style(("sans-serif", 18))
            .light_line_style(WHITE.mix(0.0))
            .draw()
            .map_err(e)?;
        for (v, label) in bounds_um(dte_lo) {
            if v >= xlo && v <= xhi {
                chart
                    .draw_series(DashedLineSeries::new(
                        [(v, ylo), (v, yhi)],
                        10,
                        6,
                        BOUNDARY.stroke_width(2),
                    ))
                    .map_err(e)?
                    .label(label)
                    .legend(|(x, y)| {
                        PathElement::new([(x, y), (x + 24, y)], BOUNDARY.stroke_width(2))
                    });
            }
        }
        for tr in traces {
            let c = color(tr.model);
            chart
                .draw_series(LineSeries::new(
                    tr.rows.iter().map(|r| (r.dte * 1e6, r.dte_rate)),
                    c.stroke_width(2),
                ))
                .map_err(e)?
                .label(tr.model.name())
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 24, y)], c.stroke_width(3)));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .label_font(("sans-serif", 16))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(e)?;
        root.present().map_err(e)?;
    }
    Ok(files)
}
