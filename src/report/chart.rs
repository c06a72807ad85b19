//! What every figure shares: the palette, the axis labels and ticks, and the
//! map of cells over speed and a swept value (`plots` draws the ODTE
//! heatmaps with it, `dynamics_plots` the maps of the motion).

use anyhow::{Result, anyhow};
use plotters::coord::Shift;
use plotters::prelude::*;

pub(crate) fn e<E: std::fmt::Debug>(x: E) -> anyhow::Error {
    anyhow!("plot: {x:?}")
}

/// Colours that stay apart on white (Tableau 10).
pub(super) const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

pub(super) fn sig(x: f64) -> String {
    let s = format!("{:.3}", x);
    let s = s.trim_end_matches('0').trim_end_matches('.').to_string();
    if x != 0.0 && (x.abs() < 0.01 || x.abs() >= 1e5) {
        format!("{x:.3e}")
    } else {
        s
    }
}

/// Ticks for a log axis from lo to hi: 1, 2, 5 times powers of ten, or
/// every 1..9 times when that gives fewer than three, so that even a range
/// within one decade is labelled.
pub(super) fn nice_log_ticks(lo: f64, hi: f64) -> Vec<f64> {
    let pick = |mantissas: &[f64]| -> Vec<f64> {
        let (k0, k1) = (lo.log10().floor() as i32 - 1, hi.log10().ceil() as i32 + 1);
        let mut v = vec![];
        for k in k0..=k1 {
            for m in mantissas {
                let t = m * 10f64.powi(k);
                if t >= lo * (1.0 - 1e-9) && t <= hi * (1.0 + 1e-9) {
                    v.push(t);
                }
            }
        }
        v
    };
    let t = pick(&[1.0, 2.0, 5.0]);
    if t.len() >= 3 {
        return t;
    }
    let t = pick(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0]);
    if t.len() >= 2 { t } else { vec![lo, hi] }
}

fn edges(v: &[f64], log: bool) -> Vec<f64> {
    let n = v.len();
    let f = |x: f64| if log { x.ln() } else { x };
    let g = |x: f64| if log { x.exp() } else { x };
    if n == 1 {
        return vec![v[0] * 0.95, v[0] * 1.05];
    }
    let mut out = vec![g(f(v[0]) - (f(v[1]) - f(v[0])) / 2.0)];
    for k in 0..n - 1 {
        out.push(g((f(v[k]) + f(v[k + 1])) / 2.0));
    }
    out.push(g(f(v[n - 1]) + (f(v[n - 1]) - f(v[n - 2])) / 2.0));
    out
}

/// A map over speed (x) and a swept value (y, logarithmic when `log_y`) on
/// `area`: one cell per (value j, speed k), coloured `colour(j, k)`, cell
/// edges halfway between the grid values. Shared by the ODTE heatmaps and
/// the maps of the motion's diagnostics.
#[allow(clippy::too_many_arguments)]
pub(super) fn cell_map<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    caption: u32,
    y_label: &str,
    speeds: &[f64],
    values: &[f64],
    log_y: bool,
    colour: &dyn Fn(usize, usize) -> RGBColor,
) -> Result<()> {
    let xe = edges(speeds, false);
    let ye = edges(values, log_y);
    let (x0, x1) = (xe[0], *xe.last().expect("edges"));
    let (y0, y1) = (ye[0], *ye.last().expect("edges"));
    let cells = (0..values.len()).flat_map(|j| {
        let (xe, ye) = (&xe, &ye);
        (0..speeds.len()).map(move |k| {
            Rectangle::new(
                [(xe[k], ye[j]), (xe[k + 1], ye[j + 1])],
                colour(j, k).filled(),
            )
        })
    });
    macro_rules! body {
        ($chart:expr) => {{
            let mut chart = $chart;
            chart
                .configure_mesh()
                .disable_mesh()
                .x_desc("pinion speed (rpm)")
                .y_desc(y_label)
                .x_label_formatter(&|x| format!("{x:.0}"))
                .y_label_formatter(&|y| sig(*y))
                .label_style(("sans-serif", 18))
                .axis_desc_style(("sans-serif", 20))
                .draw()
                .map_err(e)?;
            chart.draw_series(cells).map_err(e)?;
        }};
    }
    let mut b = ChartBuilder::on(area);
    b.caption(title, ("sans-serif", caption))
        .margin(16)
        .x_label_area_size(56)
        .y_label_area_size(90);
    if log_y {
        body!(
            b.build_cartesian_2d(
                x0..x1,
                (y0..y1).log_scale().with_key_points(nice_log_ticks(y0, y1))
            )
            .map_err(e)?
        );
    } else {
        body!(b.build_cartesian_2d(x0..x1, y0..y1).map_err(e)?);
    }
    Ok(())
}
