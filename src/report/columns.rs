//! The result columns, once: each names itself, says how it is stored and
//! where its value comes from. The CSV's header and records, the Parquet
//! schema and values, and the section and census CSVs (which take the axis
//! columns and the rest of a record) all read this list, so a new
//! diagnostic is its observer and its entry in `diagnostics` below.

use crate::config::param_spec;
use crate::engine::{Row, Status};
use crate::observe::Diagnostics;
use crate::observe::moments::METRIC_NAMES;
use crate::schedule::Lane;

/// How a column is stored (Parquet's types; the CSV writes each as text,
/// an absent value as an empty field).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// always present (the model, the status)
    Text,
    /// absent where the row has none (the motion of a diverged row)
    OptText,
    /// a swept or fixed parameter, as the config gave it (f64)
    Param,
    /// a computed value at the run's precision, NaN where the row has none
    Real,
    OptInt32,
    OptInt64,
}

/// Where a column's value is read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Source {
    Model,
    Speed,
    Viscosity,
    FilmWidth,
    /// a swept scalar parameter beyond viscosity and film width
    Param(&'static str),
    Direction,
    /// the moments, in `METRIC_NAMES` order
    Metric(usize),
    Period,
    Spread,
    Lyapunov,
    Motion,
    /// the order amplitude of `Diagnostics::harmonics[j]`
    Amp(usize),
    /// column j of the enabled plug-in observers' (`observe::plugins`)
    Plugin(usize),
    /// a cell of the refined orbit (`[diagnostics] orbits`)
    Orbit(OrbitField),
    Status,
    DivergedSample,
}

/// The refined orbit's columns, in order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OrbitField {
    Dte,
    Rate,
    Residual,
    Iterations,
    /// (multiplier 0 or 1, imaginary part)
    Multiplier(usize, bool),
    Stability,
    Floquet,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Column {
    pub name: String,
    pub kind: Kind,
    pub source: Source,
}

fn col(name: impl Into<String>, kind: Kind, source: Source) -> Column {
    Column {
        name: name.into(),
        kind,
        source,
    }
}

/// The columns of a run: the axes (model, speed, viscosity, film width, the
/// extra swept parameters, a sweep's direction), the moments, the
/// diagnostics, the status.
pub fn columns(extra: &[&'static str], sweep: bool, diag: &Diagnostics) -> Vec<Column> {
    let mut c = vec![
        col("model", Kind::Text, Source::Model),
        col("speed_rpm", Kind::Param, Source::Speed),
        col("viscosity", Kind::Param, Source::Viscosity),
        col("film_width", Kind::Param, Source::FilmWidth),
    ];
    c.extend(extra.iter().map(|k| col(*k, Kind::Param, Source::Param(k))));
    if sweep {
        c.push(col("direction", Kind::Text, Source::Direction));
    }
    c.extend(
        METRIC_NAMES
            .iter()
            .enumerate()
            .map(|(i, n)| col(*n, Kind::Real, Source::Metric(i))),
    );
    c.extend(diagnostics(diag));
    c.push(col("status", Kind::Text, Source::Status));
    c.push(col(
        "diverged_sample",
        Kind::OptInt64,
        Source::DivergedSample,
    ));
    c
}

/// The observers' columns after the moments: period and spread with a
/// section, the exponent, the motion's class with a section, then amp_<k>
/// per order, k as the config writes it, then the plug-in observers'
/// columns in registry order.
fn diagnostics(d: &Diagnostics) -> Vec<Column> {
    let mut c = vec![];
    if d.poincare_points > 0 {
        c.push(col("period", Kind::OptInt32, Source::Period));
        c.push(col("poincare_spread", Kind::Real, Source::Spread));
    }
    if d.lyapunov {
        c.push(col("lyapunov", Kind::Real, Source::Lyapunov));
    }
    if d.poincare_points > 0 {
        c.push(col("motion", Kind::OptText, Source::Motion));
    }
    for (j, k) in d.harmonics.iter().enumerate() {
        c.push(col(
            format!("amp_{}", crate::observe::order_name(*k)),
            Kind::Real,
            Source::Amp(j),
        ));
    }
    let names = crate::observe::plugins::enabled::<f64>(&d.observers)
        .into_iter()
        .flat_map(|p| p.columns().iter().copied());
    for (j, n) in names.enumerate() {
        c.push(col(n, Kind::Real, Source::Plugin(j)));
    }
    if d.orbits {
        use OrbitField as F;
        let o = |n: &str, k: Kind, f: F| col(n, k, Source::Orbit(f));
        c.extend([
            o("orbit_dte", Kind::Real, F::Dte),
            o("orbit_rate", Kind::Real, F::Rate),
            o("orbit_residual", Kind::Real, F::Residual),
            o("newton_iterations", Kind::OptInt32, F::Iterations),
            o("multiplier_1_re", Kind::Real, F::Multiplier(0, false)),
            o("multiplier_1_im", Kind::Real, F::Multiplier(0, true)),
            o("multiplier_2_re", Kind::Real, F::Multiplier(1, false)),
            o("multiplier_2_im", Kind::Real, F::Multiplier(1, true)),
            o("stability", Kind::OptText, F::Stability),
            o("floquet_exponent", Kind::Real, F::Floquet),
        ]);
    }
    c
}

/// The axis columns a record starts with (what a section or census CSV
/// keeps of it).
pub fn is_axis(s: Source) -> bool {
    matches!(
        s,
        Source::Model
            | Source::Speed
            | Source::Viscosity
            | Source::FilmWidth
            | Source::Param(_)
            | Source::Direction
    )
}

/// One value of a row.
#[derive(Clone, Debug, PartialEq)]
pub enum Cell {
    Text(&'static str),
    Owned(String),
    Param(f64),
    Real(f64),
    Int(u64),
    /// an absent value (an empty CSV field, a Parquet null)
    Empty,
}

/// The value of `source` for row k of `lane`. A row that is not `ok` has no
/// computed values: reals are NaN, the period and the motion absent.
pub fn cell(source: Source, lane: &Lane, k: usize, row: &Row) -> Cell {
    let ok = row.status == Status::Ok;
    let real = |x: f64| Cell::Real(if ok { x } else { f64::NAN });
    match source {
        Source::Model => Cell::Text(lane.opt.model.name()),
        Source::Speed => Cell::Param(lane.speeds[k]),
        Source::Viscosity => Cell::Param(lane.phys.viscosity),
        Source::FilmWidth => Cell::Param(lane.phys.film_width),
        Source::Param(key) => {
            let mut phys = lane.phys.clone();
            Cell::Param(*(param_spec(key).expect("a known parameter").field)(
                &mut phys,
            ))
        }
        Source::Direction => Cell::Text(match lane.direction {
            Some(crate::config::Direction::Down) => "down",
            _ => "up",
        }),
        Source::Metric(i) => real(row.m.reals()[i]),
        Source::Period if ok => Cell::Int(row.diag.period as u64),
        Source::Period => Cell::Empty,
        Source::Spread => real(row.diag.spread),
        Source::Lyapunov => real(row.diag.lyapunov.unwrap_or(f64::NAN)),
        // with the orbits refined, a period is one whose orbit converged
        // and is stable: a window cannot stay on an unstable one (one that
        // looked periodic was a near-periodic stretch of something else)
        Source::Motion if ok => Cell::Owned(crate::observe::lyapunov::motion(
            row.diag
                .orbit
                .map_or(row.diag.period, |o| o.motion_period()),
            row.diag.lyapunov,
        )),
        Source::Motion => Cell::Empty,
        Source::Amp(j) => real(row.diag.amps.get(j).copied().unwrap_or(f64::NAN)),
        Source::Plugin(j) => real(row.diag.extra.get(j).copied().unwrap_or(f64::NAN)),
        Source::Orbit(f) => orbit_cell(f, row),
        Source::Status => Cell::Text(row.status.name()),
        Source::DivergedSample if row.status == Status::Diverged => {
            Cell::Int(row.m.diverged_sample as u64)
        }
        Source::DivergedSample => Cell::Empty,
    }
}

/// A refined orbit's cell: empty (NaN) where the row has none; where Newton
/// did not converge only the residual and the iterations (the row keeps its
/// window's values, and says so by its empty stability).
fn orbit_cell(f: OrbitField, row: &Row) -> Cell {
    let Some(o) = row.diag.orbit.filter(|_| row.status == Status::Ok) else {
        return match f {
            OrbitField::Iterations | OrbitField::Stability => Cell::Empty,
            _ => Cell::Real(f64::NAN),
        };
    };
    let refined = |x: f64| Cell::Real(if o.converged { x } else { f64::NAN });
    match f {
        OrbitField::Dte => refined(o.dte),
        OrbitField::Rate => refined(o.rate),
        OrbitField::Residual => Cell::Real(o.residual),
        OrbitField::Iterations => Cell::Int(o.iterations as u64),
        OrbitField::Multiplier(k, im) => refined(o.multipliers[k][im as usize]),
        OrbitField::Stability if o.converged => Cell::Text(if o.leading() < 1.0 {
            "stable"
        } else {
            "unstable"
        }),
        OrbitField::Stability => Cell::Empty,
        OrbitField::Floquet => refined(o.floquet),
    }
}
