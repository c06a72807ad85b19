//! Plots of the motion's diagnostics (plotters, PNG): the bifurcation
//! diagram (Poincaré DTE against speed, both sweep directions), the order
//! plot (amp_k against speed, the plot NVH engineers read for whine), the
//! largest Lyapunov exponent under the ODTE curves and, on a two-axis grid,
//! the maps of the period (categorical) and of the exponent (diverging
//! colours centred on 0).

use super::chart::{PALETTE, nice_log_ticks};
use anyhow::{Result, anyhow};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

fn e<E: std::fmt::Debug>(x: E) -> anyhow::Error {
    anyhow!("plot: {x:?}")
}

/// (speed rpm, value) points of one branch.
pub type Branch = Vec<(f64, f64)>;

/// One lane pair of a sweep: its label, and per direction the points.
pub struct Pair {
    pub label: String,
    /// (speed rpm, section DTE µm) of the up and down branches
    pub up: Vec<(f64, f64)>,
    pub down: Vec<(f64, f64)>,
    /// per order: (name, up (speed, amp µm), down)
    pub orders: Vec<(String, Branch, Branch)>,
    /// (speed, ODTE µm) and (speed, exponent 1/s) of both branches, speed
    /// ascending (empty without `[diagnostics] lyapunov`)
    pub odte: (Branch, Branch),
    pub lyapunov: (Branch, Branch),
    /// the refined orbits (`[diagnostics] orbits`) of both branches
    pub orbits: Vec<OrbitMark>,
}

/// A row's refined periodic orbit, for the bifurcation diagram and the
/// multiplier plot.
#[derive(Clone, Copy, Debug)]
pub struct OrbitMark {
    pub speed: f64,
    /// the fixed point's DTE (µm)
    pub dte: f64,
    pub stable: bool,
    /// μ1 and μ2 (re, im)
    pub multipliers: [[f64; 2]; 2],
}

/// The series legend of a panel, boxed, at `$pos`.
macro_rules! legend {
    ($chart:expr, $pos:expr, $font:expr) => {
        $chart
            .configure_series_labels()
            .position($pos)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", $font))
            .draw()
            .map_err(e)?
    };
}

const UP: RGBColor = RGBColor(31, 119, 180);
const DOWN: RGBColor = RGBColor(255, 127, 14);

/// Figure size and panel grid for n panels of `row_h` pixels, two columns
/// when more than one.
fn layout(n: usize, row_h: u32) -> (u32, u32, usize, usize) {
    let cols = if n > 1 { 2 } else { 1 };
    let rows = n.div_ceil(cols).max(1);
    (
        if cols == 1 { 1200 } else { 1800 },
        80 + row_h * rows as u32,
        rows,
        cols,
    )
}

fn range(pts: impl Iterator<Item = (f64, f64)>) -> ((f64, f64), (f64, f64)) {
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for (x, y) in pts {
        if x.is_finite() && y.is_finite() {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
    }
    if !x0.is_finite() {
        return ((0.0, 1.0), (0.0, 1.0));
    }
    let px = ((x1 - x0) * 0.03).max(x0.abs() * 0.01).max(1e-9);
    let py = ((y1 - y0) * 0.05).max(y0.abs() * 1e-4).max(1e-9);
    ((x0 - px, x1 + px), (y0 - py, y1 + py))
}

fn bifurcation_panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, p: &Pair) -> Result<()> {
    let ((x0, x1), (y0, y1)) = range(p.up.iter().chain(&p.down).copied());
    let mut chart = ChartBuilder::on(area)
        .caption(&p.label, ("sans-serif", 22))
        .margin(14)
        .x_label_area_size(50)
        .y_label_area_size(86)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc("pinion speed (rpm)")
        .y_desc("DTE at each cycle start ψ = 0 (µm)")
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_label_formatter(&|y| format!("{y:.0}"))
        .label_style(("sans-serif", 16))
        .axis_desc_style(("sans-serif", 18))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(e)?;
    // the refined orbits' fixed points: stable filled, unstable open
    for (stable, name) in [(true, "orbit, stable"), (false, "orbit, unstable")] {
        let marks: Vec<&OrbitMark> = p.orbits.iter().filter(|o| o.stable == stable).collect();
        if marks.is_empty() {
            continue;
        }
        // under the section points (drawn after): a grey disc or a ring
        // around each refined fixed point
        let style = if stable {
            RGBColor(170, 170, 170).filled()
        } else {
            BLACK.stroke_width(2)
        };
        chart
            .draw_series(
                marks
                    .iter()
                    .map(|o| Circle::new((o.speed, o.dte), 6, style)),
            )
            .map_err(e)?
            .label(name)
            .legend(move |(x, y)| Circle::new((x + 10, y), 5, style));
    }
    for (pts, c, name, dx) in [
        (&p.up, UP, "up branch", -0.0015),
        (&p.down, DOWN, "down branch", 0.0015),
    ] {
        // the two directions side by side, a hair apart in speed, so that
        // coinciding branches stay visible
        chart
            .draw_series(
                pts.iter()
                    .map(|&(x, y)| Circle::new((x * (1.0 + dx), y), 2, c.filled())),
            )
            .map_err(e)?
            .label(name)
            .legend(move |(x, y)| Circle::new((x + 10, y), 4, c.filled()));
    }
    legend!(chart, SeriesLabelPosition::UpperRight, 15);
    Ok(())
}

/// The colour of `t` in [0, 1] from blue through grey to red.
fn ramp(t: f64) -> RGBColor {
    let t = t.clamp(0.0, 1.0);
    let mix = |a: f64, b: f64| (a + (b - a) * t) as u8;
    RGBColor(mix(31.0, 214.0), mix(119.0, 39.0), mix(180.0, 40.0))
}

fn multipliers_panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, p: &Pair) -> Result<()> {
    let r = p
        .orbits
        .iter()
        .flat_map(|o| o.multipliers.iter().map(|z| z[0].hypot(z[1])))
        .fold(1.0f64, f64::max)
        .min(4.0)
        * 1.1;
    let (lo, hi) = p
        .orbits
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), o| {
            (a.min(o.speed), b.max(o.speed))
        });
    let mut chart = ChartBuilder::on(area)
        .caption(
            format!(
                "{} (colour: speed, blue {lo:.0} to red {hi:.0} rpm)",
                p.label
            ),
            ("sans-serif", 20),
        )
        .margin(14)
        .x_label_area_size(50)
        .y_label_area_size(70)
        .build_cartesian_2d(-r..r, -r..r)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc("Re μ")
        .y_desc("Im μ")
        .label_style(("sans-serif", 16))
        .axis_desc_style(("sans-serif", 18))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(e)?;
    let grey = RGBColor(90, 90, 90);
    chart
        .draw_series(LineSeries::new(
            (0..=360).map(|k| {
                let a = (k as f64).to_radians();
                (a.cos(), a.sin())
            }),
            grey.stroke_width(2),
        ))
        .map_err(e)?
        .label("unit circle: |μ| = 1")
        .legend(move |(x, y)| PathElement::new([(x, y), (x + 24, y)], grey.stroke_width(2)));
    let span = (hi - lo).max(1e-9);
    chart
        .draw_series(p.orbits.iter().flat_map(|o| {
            let c = ramp((o.speed - lo) / span);
            o.multipliers
                .iter()
                .filter(|z| z[0].abs() <= r && z[1].abs() <= r)
                .map(move |z| Circle::new((z[0], z[1]), 3, c.filled()))
                .collect::<Vec<_>>()
        }))
        .map_err(e)?;
    legend!(chart, SeriesLabelPosition::UpperRight, 15);
    Ok(())
}

/// `<stem>_multipliers.png`: the Floquet multipliers of every refined
/// orbit in the complex plane, one panel per lane pair.
pub fn multipliers(path: &Path, title: &str, pairs: &[Pair]) -> Result<()> {
    panels(path, title, pairs, 700, &|a, p| multipliers_panel(a, p))
}

/// One panel of a figure: the lane pair drawn into its cell.
type Panel<'a> = &'a dyn Fn(&DrawingArea<BitMapBackend, Shift>, &Pair) -> Result<()>;

/// A figure of one panel per lane pair under a title, `row_h` pixels a row.
fn panels(path: &Path, title: &str, pairs: &[Pair], row_h: u32, panel: Panel) -> Result<()> {
    let (w, h, rows, cols) = layout(pairs.len(), row_h);
    let root = BitMapBackend::new(path, (w, h)).into_drawing_area();
    root.fill(&WHITE).map_err(e)?;
    let (top, body) = root.split_vertically(60);
    top.titled(title, ("sans-serif", 26)).map_err(e)?;
    for (area, p) in body.split_evenly((rows, cols)).iter().zip(pairs) {
        panel(area, p)?;
    }
    root.present().map_err(e)?;
    Ok(())
}

/// `<stem>_bifurcation.png`: one panel per lane pair.
pub fn bifurcation(path: &Path, title: &str, pairs: &[Pair]) -> Result<()> {
    panels(path, title, pairs, 560, &|a, p| bifurcation_panel(a, p))
}

fn orders_panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, p: &Pair) -> Result<()> {
    let all = p
        .orders
        .iter()
        .flat_map(|o| o.1.iter().chain(&o.2))
        .copied();
    let ((x0, x1), _) = range(all.clone());
    let ys: Vec<f64> = all
        .map(|x| x.1)
        .filter(|y| *y > 0.0 && y.is_finite())
        .collect();
    let ymax = ys.iter().copied().fold(1e-6, f64::max) * 1.6;
    // three decades below the strongest order: weaker ones are noise here
    let ymin = (ys.iter().copied().fold(f64::INFINITY, f64::min)).max(ymax * 1e-3);
    let ymin = if ymin.is_finite() && ymin < ymax {
        ymin
    } else {
        ymax * 1e-3
    };
    let ticks = nice_log_ticks(ymin, ymax);
    let mut chart = ChartBuilder::on(area)
        .caption(&p.label, ("sans-serif", 22))
        .margin(14)
        .x_label_area_size(50)
        .y_label_area_size(86)
        .build_cartesian_2d(x0..x1, (ymin..ymax).log_scale().with_key_points(ticks))
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc("pinion speed (rpm)")
        .y_desc("order amplitude amp_k (µm)")
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_label_formatter(&|v| super::chart::sig(*v))
        .label_style(("sans-serif", 16))
        .axis_desc_style(("sans-serif", 18))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(e)?;
    // runs of points above the axis' floor (an order that vanishes leaves
    // a gap, not a line along the bottom)
    let runs = |v: &Vec<(f64, f64)>| -> Vec<Vec<(f64, f64)>> {
        let mut out: Vec<Vec<(f64, f64)>> = vec![];
        let mut cur = vec![];
        for &(x, y) in v {
            if y >= ymin && y.is_finite() {
                cur.push((x, y));
            } else if !cur.is_empty() {
                out.push(std::mem::take(&mut cur));
            }
        }
        if !cur.is_empty() {
            out.push(cur);
        }
        out
    };
    for (i, (name, up, down)) in p.orders.iter().enumerate() {
        let c = PALETTE[i % PALETTE.len()];
        chart
            .draw_series(std::iter::empty::<PathElement<(f64, f64)>>())
            .map_err(e)?
            .label(format!("order {name} (up solid, down dashed)"))
            .legend(move |(x, y)| {
                PathElement::new(vec![(x - 2, y), (x + 22, y)], c.stroke_width(2))
            });
        for r in runs(up) {
            chart
                .draw_series(LineSeries::new(r, c.stroke_width(2)))
                .map_err(e)?;
        }
        for r in runs(down) {
            chart
                .draw_series(DashedLineSeries::new(r, 6, 4, c.stroke_width(2)))
                .map_err(e)?;
        }
    }
    legend!(chart, SeriesLabelPosition::LowerRight, 15);
    Ok(())
}

/// `<stem>_orders.png`: one panel per lane pair.
pub fn orders(path: &Path, title: &str, pairs: &[Pair]) -> Result<()> {
    panels(path, title, pairs, 560, &|a, p| orders_panel(a, p))
}

/// The period classes of the map and their colours.
pub const PERIOD_CLASSES: [(&str, RGBColor); 8] = [
    ("1", RGBColor(44, 160, 44)),
    ("2", RGBColor(31, 119, 180)),
    ("3", RGBColor(148, 103, 189)),
    ("4", RGBColor(23, 190, 207)),
    ("5-8", RGBColor(255, 127, 14)),
    ("9-32", RGBColor(214, 39, 40)),
    ("longer", RGBColor(140, 86, 75)),
    ("none", RGBColor(200, 200, 200)),
];

pub fn period_class(p: u32) -> usize {
    match p {
        0 => 7,
        1..=4 => p as usize - 1,
        5..=8 => 4,
        9..=32 => 5,
        _ => 6,
    }
}

/// A two-axis map: speed along x, the other axis along y; `cells[j][k]`
/// for value j and speed k (None: not ok, or no census at the cell).
pub struct CellMap<T> {
    pub title: String,
    pub y_label: String,
    pub speeds: Vec<f64>,
    pub values: Vec<f64>,
    pub log_y: bool,
    pub cells: Vec<Vec<Option<T>>>,
}

/// The period of the motion.
pub type PeriodMap = CellMap<u32>;
/// The largest Lyapunov exponent, 1/s.
pub type ChaosMap = CellMap<f64>;
/// How many attractors each point has (the census).
pub type CountMap = CellMap<u32>;

pub fn period_map(path: &Path, m: &PeriodMap) -> Result<()> {
    categorical_map(
        path,
        &m.title,
        &m.y_label,
        &m.speeds,
        &m.values,
        m.log_y,
        &m.cells,
        "period",
        &PERIOD_CLASSES,
        &period_class,
    )
}

fn line_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    caption: &str,
    y_desc: &str,
    series: &(Branch, Branch),
    zero_line: bool,
) -> Result<()> {
    let ((x0, x1), (mut y0, mut y1)) = range(series.0.iter().chain(&series.1).copied());
    if zero_line {
        y0 = y0.min(0.0);
        y1 = y1.max(0.0);
    }
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(44)
        .y_label_area_size(86)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc("pinion speed (rpm)")
        .y_desc(y_desc)
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_label_formatter(&|y| super::chart::sig(*y))
        .label_style(("sans-serif", 15))
        .axis_desc_style(("sans-serif", 17))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(e)?;
    if zero_line {
        chart
            .draw_series(LineSeries::new(
                [(x0, 0.0), (x1, 0.0)],
                BLACK.stroke_width(1),
            ))
            .map_err(e)?;
    }
    for (pts, c, name) in [
        (&series.0, UP, "up branch"),
        (&series.1, DOWN, "down branch"),
    ] {
        chart
            .draw_series(LineSeries::new(pts.iter().copied(), c.stroke_width(2)))
            .map_err(e)?
            .label(name)
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], c.stroke_width(3)));
        chart
            .draw_series(pts.iter().map(|&p| Circle::new(p, 3, c.filled())))
            .map_err(e)?;
    }
    legend!(chart, SeriesLabelPosition::UpperRight, 14);
    Ok(())
}

/// `<stem>_lyapunov.png`: per lane pair, ODTE of both branches above their
/// largest Lyapunov exponent (positive: chaotic), against speed.
pub fn exponent(path: &Path, title: &str, pairs: &[Pair]) -> Result<()> {
    panels(path, title, pairs, 760, &|area, p| {
        let (a, b) = area.split_vertically(area.dim_in_pixel().1 * 2 / 5);
        line_panel(&a, &p.label, "ODTE (µm)", &p.odte, false)?;
        line_panel(&b, "", "largest Lyapunov exponent (1/s)", &p.lyapunov, true)
    })
}

/// Diverging colours centred on 0: blue (contracting) to white to red
/// (chaotic), each side scaled to its own extreme, since contraction in
/// contact (~ -2000 1/s) is several times the largest chaotic exponent.
fn diverging(z: f64, neg: f64, pos: f64) -> RGBColor {
    let lerp = |a: (f64, f64, f64), t: f64| {
        RGBColor(
            (255.0 + (a.0 - 255.0) * t) as u8,
            (255.0 + (a.1 - 255.0) * t) as u8,
            (255.0 + (a.2 - 255.0) * t) as u8,
        )
    };
    if z < 0.0 {
        lerp((33.0, 102.0, 172.0), (z / neg).clamp(0.0, 1.0).sqrt())
    } else {
        lerp((178.0, 24.0, 43.0), (z / pos).clamp(0.0, 1.0).sqrt())
    }
}

/// Ticks of the diverging colour bar at round exponents: 0 and up to four a
/// side, 1, 2 or 5 times a power of ten apart, as positions in [-1, 1].
fn diverging_ticks(neg: f64, pos: f64) -> Vec<f64> {
    let step = |x: f64| {
        let raw = x / 4.0;
        let p = 10f64.powf(raw.log10().floor());
        [1.0, 2.0, 5.0, 10.0]
            .into_iter()
            .map(|m| m * p)
            .find(|s| *s >= raw)
            .unwrap_or(10.0 * p)
    };
    let mut t = vec![0.0];
    for (extreme, sign) in [(neg.abs(), -1.0), (pos, 1.0)] {
        let s = step(extreme);
        let mut z = s;
        while z <= extreme * (1.0 + 1e-9) {
            t.push(sign * z / extreme);
            z += s;
        }
    }
    t.sort_by(f64::total_cmp);
    t
}

pub fn chaos_map(path: &Path, m: &ChaosMap) -> Result<()> {
    let root = BitMapBackend::new(path, (1200, 760)).into_drawing_area();
    root.fill(&WHITE).map_err(e)?;
    let (main, bar) = root.split_horizontally(1200 - 170);
    let zs: Vec<f64> = m
        .cells
        .iter()
        .flatten()
        .flatten()
        .copied()
        .filter(|z| z.is_finite())
        .collect();
    let neg = zs.iter().copied().fold(-1.0f64, f64::min);
    let pos = zs.iter().copied().fold(1.0f64, f64::max);
    super::chart::cell_map(
        &main,
        &m.title,
        22,
        &m.y_label,
        &m.speeds,
        &m.values,
        m.log_y,
        &|j, k| match m.cells[j][k] {
            Some(z) if z.is_finite() => diverging(z, neg, pos),
            _ => RGBColor(200, 200, 200),
        },
    )?;
    // the colour bar: 0 in the middle, each side to its extreme
    let mut cb = ChartBuilder::on(&bar)
        .margin_top(60)
        .margin_bottom(72)
        .margin_right(10)
        .y_label_area_size(80)
        .caption("exponent (1/s)", ("sans-serif", 18))
        .build_cartesian_2d(0.0..1.0, -1.0..1.0)
        .map_err(e)?;
    cb.configure_mesh()
        .disable_x_mesh()
        .disable_x_axis()
        .disable_y_mesh()
        .y_labels(0)
        .draw()
        .map_err(e)?;
    // tick marks and labels at round exponents, placed by hand (the two
    // sides of the bar have their own scales)
    let base = bar.get_base_pixel();
    for t in diverging_ticks(neg, pos) {
        let z = if t < 0.0 { -t * neg } else { t * pos };
        let (x, y) = cb.backend_coord(&(0.0, t));
        let (x, y) = (x - base.0, y - base.1);
        bar.draw(&PathElement::new([(x - 6, y), (x, y)], BLACK))
            .map_err(e)?;
        bar.draw(&Text::new(
            format!("{:.0}", z.round() + 0.0),
            (x - 72, y - 8),
            ("sans-serif", 16),
        ))
        .map_err(e)?;
    }
    let n = 100;
    cb.draw_series((0..n).map(|i| {
        let a = -1.0 + 2.0 * i as f64 / n as f64;
        let b = -1.0 + 2.0 * (i + 1) as f64 / n as f64;
        let t = 0.5 * (a + b);
        let z = if t < 0.0 { -t * neg } else { t * pos };
        Rectangle::new([(0.0, a), (1.0, b)], diverging(z, neg, pos).filled())
    }))
    .map_err(e)?;
    root.present().map_err(e)?;
    Ok(())
}

const COUNT_CLASSES: [(&str, RGBColor); 5] = [
    ("1", RGBColor(230, 230, 230)),
    ("2", RGBColor(31, 119, 180)),
    ("3", RGBColor(255, 127, 14)),
    ("4", RGBColor(214, 39, 40)),
    ("5 or more", RGBColor(148, 103, 189)),
];

/// `<stem>_attractors.png`: the coexistence map, a categorical heatmap like
/// the period map; where there are two or more, a sweep's hysteresis lives.
pub fn attractor_map(path: &Path, m: &CountMap) -> Result<()> {
    let period: Vec<Vec<Option<u32>>> = m
        .cells
        .iter()
        .map(|r| r.iter().map(|c| c.map(|n| n.max(1))).collect())
        .collect();
    categorical_map(
        path,
        &m.title,
        &m.y_label,
        &m.speeds,
        &m.values,
        m.log_y,
        &period,
        "attractors",
        &COUNT_CLASSES,
        &|n| (n as usize).clamp(1, 5) - 1,
    )
}

#[allow(clippy::too_many_arguments)]
fn categorical_map(
    path: &Path,
    title: &str,
    y_label: &str,
    speeds: &[f64],
    values: &[f64],
    log_y: bool,
    cells_of: &[Vec<Option<u32>>],
    legend_title: &str,
    classes: &[(&str, RGBColor)],
    class: &dyn Fn(u32) -> usize,
) -> Result<()> {
    let root = BitMapBackend::new(path, (1200, 760)).into_drawing_area();
    root.fill(&WHITE).map_err(e)?;
    let (main, legend) = root.split_horizontally(1200 - 170);
    super::chart::cell_map(
        &main,
        title,
        22,
        y_label,
        speeds,
        values,
        log_y,
        &|j, k| match cells_of[j][k] {
            Some(p) => classes[class(p)].1,
            None => WHITE,
        },
    )?;
    legend
        .draw(&Text::new(
            legend_title.to_string(),
            (10, 70),
            ("sans-serif", 20),
        ))
        .map_err(e)?;
    for (i, (name, c)) in classes.iter().enumerate() {
        let y = 110 + 40 * i as i32;
        legend
            .draw(&Rectangle::new([(12, y), (42, y + 26)], c.filled()))
            .map_err(e)?;
        legend
            .draw(&Text::new(
                name.to_string(),
                (52, y + 4),
                ("sans-serif", 18),
            ))
            .map_err(e)?;
    }
    root.present().map_err(e)?;
    Ok(())
}

/// The basin image of `basins`: N × N starts, DTE along x, rate along y.
pub struct Basins {
    pub title: String,
    pub n: usize,
    /// the starting DTE range (µm, absolute) and rate range (m/s)
    pub dte_um: [f64; 2],
    pub rate: [f64; 2],
    /// attractor per start, start = row · n + column
    pub attractor: Vec<usize>,
    /// one line per attractor
    pub legend: Vec<String>,
}

/// `basins --plot`: the cells coloured by attractor (0, the largest basin,
/// first colour), the legend below the image.
pub fn basin_image(path: &Path, b: &Basins) -> Result<()> {
    let shown = b.legend.len().min(12);
    let legend_h = 30 + 26 * shown as u32;
    let root = BitMapBackend::new(path, (1000, 900 + legend_h)).into_drawing_area();
    root.fill(&WHITE).map_err(e)?;
    let (main, legend) = root.split_vertically(900);
    let n = b.n as f64;
    let (x0, x1) = (b.dte_um[0], b.dte_um[1]);
    let (y0, y1) = (b.rate[0], b.rate[1]);
    let (dx, dy) = ((x1 - x0) / n, (y1 - y0) / n);
    let colour = |a: usize| PALETTE[a % PALETTE.len()];
    let mut chart = ChartBuilder::on(&main)
        .caption(&b.title, ("sans-serif", 22))
        .margin(16)
        .x_label_area_size(56)
        .y_label_area_size(90)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(e)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("DTE at the start (µm)")
        .y_desc("DTE rate at the start (m/s)")
        .x_label_formatter(&|x| format!("{x:.1}"))
        .y_label_formatter(&|y| format!("{:.2}", if y.abs() < 1e-9 { 0.0 } else { *y }))
        .label_style(("sans-serif", 18))
        .axis_desc_style(("sans-serif", 20))
        .draw()
        .map_err(e)?;
    chart
        .draw_series(b.attractor.iter().enumerate().map(|(s, &a)| {
            let (row, col) = ((s / b.n) as f64, (s % b.n) as f64);
            Rectangle::new(
                [
                    (x0 + col * dx, y0 + row * dy),
                    (x0 + (col + 1.0) * dx, y0 + (row + 1.0) * dy),
                ],
                colour(a).filled(),
            )
        }))
        .map_err(e)?;
    for (i, line) in b.legend.iter().take(shown).enumerate() {
        let y = 10 + 26 * i as i32;
        legend
            .draw(&Rectangle::new(
                [(110, y), (134, y + 20)],
                colour(i).filled(),
            ))
            .map_err(e)?;
        legend
            .draw(&Text::new(line.clone(), (144, y + 2), ("sans-serif", 18)))
            .map_err(e)?;
    }
    if b.legend.len() > shown {
        legend
            .draw(&Text::new(
                format!("… {} more (see the CSV)", b.legend.len() - shown),
                (144, 10 + 26 * shown as i32),
                ("sans-serif", 18),
            ))
            .map_err(e)?;
    }
    root.present().map_err(e)?;
    Ok(())
}
