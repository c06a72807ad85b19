//! The cycle map a branch is followed on (MODEL.md §12): P_N(x; Ω) and its
//! derivatives at the asked points, every ask of a round integrated in one
//! run of the seam (`orbit::Round`: the engine on either backend, or the
//! RK45 reference), and the orbit's shape at a converged one.
//!
//! An ask integrates seven tasks from ψ = 0: x, its companions at ±d along
//! e and along ė (J = DP_N by central differences, as `orbit::refine`),
//! and x at Ω ± dΩ (∂P_N/∂Ω). Under mesh-locked stepping the steps of a
//! segment are ⌈L/ℓ(Ω)⌉: where ±dΩ straddles a change of that count (every
//! ~10 rpm a segment's count moves by one; dΩ = 0.01 rpm straddles one about
//! once in 500 asks) the two maps differ by the difference of their
//! truncation errors (with the film's sub-legs ~1e-12 m) and ∂P_N/∂Ω is
//! off by that over 2 dΩ, ~5e-11 m/rpm against ~1e-8 m/rpm along a branch:
//! the corrector converges a little slower there and its point is still a
//! fixed point of the map at its own Ω. Event location is in the map's own
//! terms: the test functions are read off the converged points' J.

use super::Family;
use crate::config::Simulation;
use crate::engine::TaskOut;
use crate::observe::Diagnostics;
use crate::orbit::{Round, eigenvalues, mesh_period};
use crate::schedule::Lane;
use crate::solver::Start;
use anyhow::Result;
use std::collections::BTreeMap;

/// What a branch asks: P_N at x (e from static equilibrium, ė) and rpm.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ask {
    pub family: usize,
    pub period: u32,
    pub x: [f64; 2],
    pub rpm: f64,
}

/// The map's answer: F = P_N(x) − x, |F| (m, the rate over ω_n), J =
/// DP_N, its eigenvalues, ∂P_N/∂Ω (per rpm), the orbit's points P(x) …
/// P_N(x); at a converged point (|F| ≤ the evaluator's tolerance) also the
/// orbit's contact changes per period and its nearest approach to a flank.
#[derive(Clone, Debug, PartialEq)]
pub struct Answer {
    pub f: [f64; 2],
    pub residual: f64,
    pub jacobian: [[f64; 2]; 2],
    pub multipliers: [[f64; 2]; 2],
    pub dw: [f64; 2],
    pub orbit: Vec<[f64; 2]>,
    pub changes: u32,
    pub graze_gap: f64,
    /// the orbit's metrics over four periods of its samples (`shape`)
    pub metrics: crate::observe::moments::Metrics<f64>,
}

/// Evaluates a round's asks (None where a task diverged).
pub trait MapEval {
    fn eval(&mut self, families: &[Family], asks: &[Ask]) -> Result<Vec<Option<Answer>>>;
}

/// The companions' offsets: along e (m; along ė ω_n times it) and in speed
/// (rpm). f64 maps only (the branches refuse f32: `branches::check_config`).
pub const OFFSET: f64 = 1e-10;
pub const SPEED_OFFSET: f64 = 0.01;

/// Tasks per ask.
const TASKS: usize = 7;

/// The seam as the map: every ask of a round in one run per period (the
/// window long enough for the slowest speed, the section ring for the
/// fastest), or, with `bucket` > 1, per period and window within that
/// ratio (the CPU path runs each task's window whole, so windows far longer
/// than a task needs are its time lost; on a GPU the lanes run side by
/// side and one run per period is the shortest).
pub struct EngineMap<'a> {
    pub sim: Simulation,
    pub round: Box<Round<'a>>,
    pub bucket: f64,
    /// an answer this close to a fixed point has its shape read
    pub tol: f64,
}

impl MapEval for EngineMap<'_> {
    fn eval(&mut self, families: &[Family], asks: &[Ask]) -> Result<Vec<Option<Answer>>> {
        let dt = self.sim.dt;
        // (period, window bucket) → the asks
        let mut groups: BTreeMap<(u32, i64), Vec<usize>> = BTreeMap::new();
        for (i, a) in asks.iter().enumerate() {
            // a corrector gone astray (a speed of no sense, a state not a
            // number) gets no answer: its step is halved, or it ends
            if !(a.rpm > 2.0 * SPEED_OFFSET
                && a.rpm.is_finite()
                && a.x.iter().all(|v| v.is_finite()))
            {
                continue;
            }
            let lane = &families[a.family].lane;
            let w = window_samples(lane, a.rpm - SPEED_OFFSET, a.period, dt);
            let b = if self.bucket > 1.0 {
                (w as f64).ln().div_euclid(self.bucket.ln()) as i64
            } else {
                0
            };
            groups.entry((a.period, b)).or_default().push(i);
        }
        let mut out: Vec<Option<Answer>> = vec![None; asks.len()];
        for ((n, _), idx) in groups {
            let mut w = 0;
            let mut ring = 0;
            let mut tasks = Vec::with_capacity(TASKS * idx.len());
            for &i in &idx {
                let a = &asks[i];
                let lane = &families[a.family].lane;
                w = w.max(window_samples(lane, a.rpm - SPEED_OFFSET, n, dt));
                let wn = lane.phys.derived().omega_n;
                let (de, dv) = (OFFSET, OFFSET * wn);
                for (d, rpm) in [
                    ([0.0, 0.0], a.rpm),
                    ([de, 0.0], a.rpm),
                    ([-de, 0.0], a.rpm),
                    ([0.0, dv], a.rpm),
                    ([0.0, -dv], a.rpm),
                    ([0.0, 0.0], a.rpm + SPEED_OFFSET),
                    ([0.0, 0.0], a.rpm - SPEED_OFFSET),
                ] {
                    tasks.push(Lane {
                        speeds: vec![rpm],
                        direction: None,
                        init: Start {
                            e: a.x[0] + d[0],
                            v: a.x[1] + d[1],
                            psi: 0,
                            frac: 0,
                            cycles: 0,
                        },
                        ..lane.clone()
                    });
                }
            }
            for t in &tasks {
                let cycles = (w as f64 * dt / mesh_period(t, t.speeds[0])).ceil() as u32;
                ring = ring.max(cycles + 3);
            }
            let sim = Simulation {
                discard: 0,
                average: w,
                diag: Diagnostics {
                    poincare_points: ring,
                    ..Diagnostics::none()
                },
                ..self.sim.clone()
            };
            let res = (self.round)(&tasks, &sim)?;
            for (k, &i) in idx.iter().enumerate() {
                let a = &asks[i];
                let lane = &families[a.family].lane;
                out[i] = answer(a, lane, &res[TASKS * k..TASKS * (k + 1)]);
                if let Some(ans) = out[i].as_mut()
                    && ans.residual <= self.tol
                {
                    let sh = super::shape::shape(lane, &self.sim, a.x, a.rpm, n);
                    ans.changes = sh.changes;
                    ans.graze_gap = sh.graze_gap;
                    ans.metrics = sh.metrics;
                }
            }
        }
        Ok(out)
    }
}

/// Samples a task of n cycles at rpm needs for its section to hold P_n
/// (`orbit`'s window).
pub fn window_samples(lane: &Lane, rpm: f64, n: u32, dt: f64) -> u32 {
    (n as f64 * mesh_period(lane, rpm) / dt).ceil() as u32 + 2
}

/// An ask's answer from its seven tasks: each task's n-th section point is
/// its P_n.
fn answer(a: &Ask, lane: &Lane, t: &[TaskOut]) -> Option<Answer> {
    let n = a.period as usize;
    let maps: Option<Vec<[f64; 2]>> = t
        .iter()
        .map(|t| {
            t.end?;
            t.points.first()?.sections.get(n - 1).copied()
        })
        .collect();
    let y = maps?;
    let wn = lane.phys.derived().omega_n;
    let (de2, dv2) = (2.0 * OFFSET, 2.0 * OFFSET * wn);
    let j = [
        [(y[1][0] - y[2][0]) / de2, (y[3][0] - y[4][0]) / dv2],
        [(y[1][1] - y[2][1]) / de2, (y[3][1] - y[4][1]) / dv2],
    ];
    let f = [y[0][0] - a.x[0], y[0][1] - a.x[1]];
    let dw = [
        (y[5][0] - y[6][0]) / (2.0 * SPEED_OFFSET),
        (y[5][1] - y[6][1]) / (2.0 * SPEED_OFFSET),
    ];
    let orbit = t[0].points[0].sections[..n].to_vec();
    Some(Answer {
        f,
        residual: f[0].hypot(f[1] / wn),
        jacobian: j,
        multipliers: eigenvalues(j),
        dw,
        orbit,
        changes: 0,
        graze_gap: f64::NAN,
        metrics: Default::default(),
    })
}
