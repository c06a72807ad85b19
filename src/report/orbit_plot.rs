//! The `orbit` command's plot: one period of the refined orbit in the
//! phase plane (DTE rate against DTE), its fixed point at ψ = 0 marked, the
//! backlash boundaries ±b where they fall in range, the multipliers in the
//! caption.

use crate::orbit::Orbit;
use crate::schedule::Lane;
use anyhow::{Result, anyhow};
use plotters::prelude::*;
use std::path::Path;

fn e<E: std::fmt::Debug>(x: E) -> anyhow::Error {
    anyhow!("plot: {x:?}")
}

fn padded(lo: f64, hi: f64) -> (f64, f64) {
    let pad = (0.08 * (hi - lo)).max(1e-9);
    (lo - pad, hi + pad)
}

/// `rows`: (t, DTE, rate) from the fixed point; `b` the half backlash (m).
pub fn phase_plane(
    png: &Path,
    rows: &[[f64; 3]],
    b: f64,
    o: &Orbit,
    lane: &Lane,
    rpm: f64,
) -> Result<()> {
    let root = BitMapBackend::new(png, (1100, 800)).into_drawing_area();
    root.fill(&WHITE).map_err(e)?;
    let (xlo, xhi) = padded(
        rows.iter()
            .map(|r| r[1] * 1e6)
            .fold(f64::INFINITY, f64::min),
        rows.iter()
            .map(|r| r[1] * 1e6)
            .fold(f64::NEG_INFINITY, f64::max),
    );
    let (ylo, yhi) = padded(
        rows.iter().map(|r| r[2]).fold(f64::INFINITY, f64::min),
        rows.iter().map(|r| r[2]).fold(f64::NEG_INFINITY, f64::max),
    );
    let mu = |z: [f64; 2]| format!("{:.4}{:+.4}i", z[0], z[1]);
    let caption = format!(
        "{} {rpm} rpm: period-{} orbit, {}, μ = {}, {}",
        lane.opt.model.name(),
        o.period,
        if o.stable() { "stable" } else { "unstable" },
        mu(o.multipliers[0]),
        mu(o.multipliers[1])
    );
    let mut chart = ChartBuilder::on(&root)
        .caption(caption, ("sans-serif", 22))
        .margin(14)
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
        .draw()
        .map_err(e)?;
    let grey = RGBColor(90, 90, 90);
    for v in [b * 1e6, -b * 1e6] {
        if v > xlo && v < xhi {
            chart
                .draw_series(DashedLineSeries::new(
                    [(v, ylo), (v, yhi)],
                    10,
                    6,
                    grey.stroke_width(2),
                ))
                .map_err(e)?
                .label(format!("flank contact, DTE = {:+.0} µm", v))
                .legend(move |(x, y)| {
                    PathElement::new([(x, y), (x + 24, y)], grey.stroke_width(2))
                });
        }
    }
    let blue = RGBColor(31, 119, 180);
    chart
        .draw_series(LineSeries::new(
            rows.iter().map(|r| (r[1] * 1e6, r[2])),
            blue.stroke_width(2),
        ))
        .map_err(e)?
        .label("one period")
        .legend(move |(x, y)| PathElement::new([(x, y), (x + 24, y)], blue.stroke_width(3)));
    let red = RGBColor(214, 39, 40);
    let (x0, y0) = (rows[0][1] * 1e6, rows[0][2]);
    chart
        .draw_series([Circle::new((x0, y0), 7, red.filled())])
        .map_err(e)?
        .label("fixed point at ψ = 0")
        .legend(move |(x, y)| Circle::new((x + 12, y), 6, red.filled()));
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 16))
        .draw()
        .map_err(e)?;
    root.present().map_err(e)?;
    Ok(())
}
