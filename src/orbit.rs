//! Periodic orbits by shooting (MODEL.md §10–11): a period-N orbit is a
//! fixed point of the N-cycle Poincaré map P_N at ψ = 0, found by Newton on
//! F(x) = P_N(x) − x, x = (e, ė); its stability is the eigenvalues of the
//! map's Jacobian J = DP_N, the Floquet multipliers.
//!
//! Built on the seam (`engine::integrate`), on either backend, all orbits
//! of a round at once. Under mesh-locked stepping ψ = 0 is a step boundary,
//! and the section observer records the integration's own state there, so
//! a task started at ψ = 0 from x with the section on reads P(x), P²(x), …
//! off its section points: the map is exactly the one the run integrates
//! (its substeps, its contact events), not an interpolation. Each Newton
//! iteration integrates five tasks per orbit, x and four companions offset
//! both ways along e and along ė, and J is their central difference, which
//! takes in every contact transition's saltation on the way. Sample-locked stepping
//! has no step at ψ = 0 and is refused.

use crate::config::Simulation;
use crate::engine::{Kernels, OrbitCells, Row, Status, TaskOut, integrate};
use crate::gpu::Gpu;
use crate::model::{Params, Speed};
use crate::observe::Diagnostics;
use crate::schedule::Lane;
use crate::solver::rk45::Rk45;
use crate::solver::{Start, Window, run_lane_observed};
use crate::stepping::Stepping;
use anyhow::{Result, bail};
use std::collections::BTreeMap;

/// Tasks per orbit and Newton iteration: the iterate, then the companions
/// at ±offset along e and along ė.
const COMPANIONS: usize = 5;

/// An iterate Newton stepped from, and the step.
#[derive(Clone, Copy, Debug)]
struct Accepted {
    x: [f64; 2],
    residual: f64,
    jacobian: [[f64; 2]; 2],
    step: [f64; 2],
}

impl Accepted {
    /// Puts `o` at the next halving of the step (and back to this
    /// iterate's residual and Jacobian), unless the halvings are spent.
    fn retry_halved(&self, o: &mut Orbit, halvings: &mut u32) -> bool {
        if *halvings >= MAX_HALVINGS {
            return false;
        }
        *halvings += 1;
        let h = 0.5f64.powi(*halvings as i32);
        o.x = [self.x[0] + h * self.step[0], self.x[1] + h * self.step[1]];
        o.residual = self.residual;
        o.jacobian = self.jacobian;
        o.multipliers = eigenvalues(self.jacobian);
        true
    }
}

/// Halvings of a Newton step that did not lower |F| before it is taken
/// anyway.
const MAX_HALVINGS: u32 = 6;

/// Newton's settings, per precision.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Newton {
    pub max_iterations: u32,
    /// converged when |F| ≤ this (m; the rate scaled by 1/ω_n, as the
    /// section's tolerance is), at least `tolerance_ulps` of the orbit's
    /// magnitude (`Newton::at`)
    pub tolerance: f64,
    /// the companions' offset along e (m; along ė: this times ω_n), at
    /// least `offset_ulps` of the orbit's magnitude
    pub offset: f64,
    /// the maps are rounded to f32: the companions start from f32 states
    pub f32_maps: bool,
}

/// A Newton iteration's tolerance and offsets at an iterate (`Newton::at`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Scaled {
    pub tolerance: f64,
    /// the offsets along e and ė (m, m/s)
    pub de: f64,
    pub dv: f64,
}

/// The f32 settings in ulps of the orbit's magnitude max(|e|, |ė|/ω_n)
/// (the map's rounding is a number of ulps of the state, not of a metre).
/// The absolute values were sized on orbits of a few µm, where an ulp is
/// 4.5e-13 m: 1e-10 m is 220 ulps there, 3e-9 m 6600. At a back-flank orbit
/// (|e| ≈ 4e-4 m, an ulp 2.9e-11 m) the absolute tolerance is 3 ulps, which
/// a map of hundreds of f32 steps may never meet (the maps' own floor,
/// measured: 5 ulps at a 33 µm orbit), and the offset 100 ulps, which the
/// rounding of the companions' starts and maps spoils. Measured on DNF
/// fourier30 0.25 Pa s, 4 substeps, the period-2 orbit: |μ1| in f32 on the
/// GPU 0.602 (absolute offset), 0.673 (800 ulps), 0.605 (2000), 0.536
/// (6600), 1.06 (20,000: the map's curvature) at 1600 rpm, where f64 gives
/// 0.536; 0.552, 0.532, 0.536, 0.556 at 1560 rpm (f64 0.536). 3.5 rpm below
/// its doubling (1620 rpm, f64 0.953) f32 gives 0.939 at 6600 ulps: near
/// |μ| = 1, f32 multipliers are good to ~2%. f64's absolute values are 1e11
/// ulps and more of any orbit: they stand.
pub const F32_TOLERANCE_ULPS: f64 = 30.0;
pub const F32_OFFSET_ULPS: f64 = 6600.0;

/// The spacing of f32 values at x (an ulp).
pub fn f32_ulp(x: f64) -> f64 {
    let a = (x.abs() as f32).max(f32::MIN_POSITIVE);
    (f32::from_bits(a.to_bits() + 1) - a) as f64
}

impl Newton {
    /// The tolerance and the offsets at iterate x (e from static
    /// equilibrium, ė): the precision's absolute values, raised in f32 to
    /// its ulps of the orbit's magnitude.
    pub fn at(&self, x: [f64; 2], omega_n: f64) -> Scaled {
        let (tol, off) = if self.f32_maps {
            let ulp = f32_ulp(x[0].abs().max(x[1].abs() / omega_n));
            (
                self.tolerance.max(F32_TOLERANCE_ULPS * ulp),
                self.offset.max(F32_OFFSET_ULPS * ulp),
            )
        } else {
            (self.tolerance, self.offset)
        };
        Scaled {
            tolerance: tol,
            de: off,
            dv: off * omega_n,
        }
    }

    /// A companion's start as the map sees it: rounded to f32 where the
    /// maps are.
    pub fn start(&self, x: f64) -> f64 {
        if self.f32_maps { x as f32 as f64 } else { x }
    }
}

impl Newton {
    /// J is a central difference: a forward one's truncation, the offset
    /// times the map's curvature, is what limits it at an impact (forward
    /// at 1e-7 m put the f32 multipliers up to 0.8 off RK45's at the
    /// impacting points of tests/orbits.rs), and central leaves its square.
    /// The map can still curve within 1e-7 m: on the heavily impacting
    /// down branch of MWF at 0.25 Pa s (1723 rpm, the orbit near a graze)
    /// J's first entry is −2.697 at offsets 1e-10 and 1e-9 m, −2.690 at
    /// 1e-8, −3.23 at 1e-7, and the multipliers go from 0.019 ± 0.717i to a
    /// spurious saddle (−1.29, 0.80) on both backends alike. So the offset
    /// is as small as the rounding allows. f64: |F| to 1e-12 m (1e-7 of
    /// the paper's DTE deviations; the map's rounding is ~1e-20 m), offset
    /// 1e-10 m (rounding 1e-10 of it). f32: a map of a few hundred steps is
    /// rounded to ~1e-11 m (an ulp of a 5 µm deviation is 5e-13 m, a random
    /// walk over the steps), so |F| to 1e-10 m, and the offset 3e-9 m,
    /// where that rounding is up to 3e-3 of it (measured: multipliers
    /// within 8.9e-4 of CPU f64 at the impacting points, determinants
    /// within 5.8e-4 of Liouville's in contact).
    pub fn for_precision(f32_precision: bool) -> Self {
        if f32_precision {
            Newton {
                max_iterations: 16,
                tolerance: 1e-10,
                offset: 3e-9,
                f32_maps: true,
            }
        } else {
            Newton {
                max_iterations: 16,
                tolerance: 1e-12,
                offset: 1e-10,
                f32_maps: false,
            }
        }
    }
}

/// An orbit to refine: the lane (its parameters and first speed), a guess
/// of the fixed point at ψ = 0 and the period in mesh cycles.
#[derive(Clone, Debug)]
pub struct Seed {
    pub lane: Lane,
    pub x: [f64; 2],
    pub period: u32,
}

/// A refined orbit.
#[derive(Clone, Debug, PartialEq)]
pub struct Orbit {
    /// the fixed point at ψ = 0 (e from static equilibrium, m; ė, m/s):
    /// the last iterate
    pub x: [f64; 2],
    /// |P_N(x) − x| there (m, rate scaled by 1/ω_n)
    pub residual: f64,
    /// Newton updates taken
    pub iterations: u32,
    pub converged: bool,
    /// the Floquet multipliers (re, im), |μ1| ≥ |μ2|, of J at `x`
    pub multipliers: [[f64; 2]; 2],
    /// J = DP_N at `x`, row-major
    pub jacobian: [[f64; 2]; 2],
    pub period: u32,
    /// the mesh period T_m (s)
    pub mesh_period: f64,
    /// where converged, the orbit's N points at ψ = 0, P(x) … P_N(x) (the
    /// last is x to |F|)
    pub points: Vec<[f64; 2]>,
}

impl Orbit {
    /// ln|μ1| / (N·T_m) (1/s): the orbit's rate of contraction (< 0) or
    /// divergence.
    pub fn floquet_exponent(&self) -> f64 {
        modulus(self.multipliers[0]).ln() / (self.period as f64 * self.mesh_period)
    }

    /// Converged, and both multipliers inside the unit circle (a Newton
    /// that did not converge has no orbit to be stable).
    pub fn stable(&self) -> bool {
        self.converged && modulus(self.multipliers[0]) < 1.0
    }

    /// How far the points can be from the exact orbit's (m, rate over ω_n):
    /// `error_bound` of its residual and multipliers, capped at
    /// `ERROR_CAP_REL` of its magnitude.
    pub fn error(&self, omega_n: f64) -> f64 {
        error_bound(
            self.residual,
            self.multipliers,
            magnitude(&self.points, omega_n),
        )
    }
}

/// The largest of |e| and |ė|/ω_n over points: an orbit's magnitude.
pub fn magnitude(points: &[[f64; 2]], omega_n: f64) -> f64 {
    points
        .iter()
        .map(|x| x[0].abs().max(x[1].abs() / omega_n))
        .fold(0.0, f64::max)
}

/// The cap of `error_bound`, a fraction of the orbit's magnitude: distinct
/// orbits lie micrometres apart (the two points of a period-2 orbit 3.5
/// rpm past its doubling, 1.2 µm), while a bound that divides by a
/// multiplier's distance from 1 can grow without limit.
pub const ERROR_CAP_REL: f64 = 1e-3;

/// A fixed point refined to residual r lies within |(J − I)⁻¹| r of the
/// exact one, about r / min_i |1 − μ_i| for the multipliers μ_i of J (not
/// r / (1 − |μ1|): that is negative for an unstable orbit, and infinite for
/// a period-2 orbit just past its doubling, where μ1 → +1 from a μ of the
/// period-1 orbit's near −1); capped at `ERROR_CAP_REL` of `size`, the
/// orbit's magnitude, where a multiplier is near 1.
pub fn error_bound(residual: f64, multipliers: [[f64; 2]; 2], size: f64) -> f64 {
    let near = multipliers
        .iter()
        .map(|z| (1.0 - z[0]).hypot(z[1]))
        .fold(f64::INFINITY, f64::min);
    let cap = ERROR_CAP_REL * size;
    if near.is_finite() && near > 0.0 {
        (residual / near).min(cap)
    } else {
        cap
    }
}

fn modulus(z: [f64; 2]) -> f64 {
    z[0].hypot(z[1])
}

/// The eigenvalues of a 2x2 matrix, (re, im), the larger modulus first.
pub fn eigenvalues(j: [[f64; 2]; 2]) -> [[f64; 2]; 2] {
    let tr = j[0][0] + j[1][1];
    let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
    let h = 0.5 * tr;
    let disc = h * h - det;
    if disc >= 0.0 {
        let s = disc.sqrt();
        // the root away from cancellation, the other from the product
        let big = if h >= 0.0 { h + s } else { h - s };
        let small = if big != 0.0 { det / big } else { 0.0 };
        [[big, 0.0], [small, 0.0]]
    } else {
        let s = (-disc).sqrt();
        [[h, s], [h, -s]]
    }
}

/// The mesh period at `rpm` (s).
pub fn mesh_period(lane: &Lane, rpm: f64) -> f64 {
    60.0 / (lane.phys.teeth_pinion * rpm)
}

/// Samples a task of `n` cycles at `rpm` needs for the section to hold
/// P_n: the window to the n-th ψ = 0 and two samples more (the section
/// point of a step that holds a sample is recorded at the next sample).
fn window(lane: &Lane, rpm: f64, n: u32, dt: f64) -> u32 {
    (n as f64 * mesh_period(lane, rpm) / dt).ceil() as u32 + 2
}

/// Integrates a round's tasks under a round's simulation: the seam, or a
/// reference solver (`rk45_round`).
pub type Round<'a> = dyn FnMut(&[Lane], &Simulation) -> Result<Vec<TaskOut>> + 'a;

/// Refines every seed by Newton on the engine (the GPU when `gpu` holds it
/// and its kernels, else the CPU path), all of a round's tasks in one
/// `integrate` per window length (orbits of one speed and period share
/// one). Seeds that fail (a task diverged, F not below the tolerance after
/// `max_iterations`) come back with `converged` false and their last
/// iterate. `stop()` true ends the refinement with `stop::Interrupted`.
pub fn refine(
    seeds: &[Seed],
    sim: &Simulation,
    gpu: Option<(&Gpu, &Kernels)>,
    newton: &Newton,
    stop: &(dyn Fn() -> bool + Sync),
) -> Result<Vec<Orbit>> {
    refine_with(seeds, sim, newton, stop, &mut |tasks, round_sim| {
        Ok(integrate(tasks, round_sim, gpu, &|_, _| {}, stop)?.tasks)
    })
}

/// RK45 in f64 at `rtol` on the CPU (in parallel): its section points are
/// its own states at ψ = 0, where it breaks its steps, so its map is the
/// flow's to its tolerance: the reference the RK4 map's orbits are held
/// to.
pub fn rk45_round(rtol: f64) -> impl FnMut(&[Lane], &Simulation) -> Result<Vec<TaskOut>> {
    move |tasks, sim| {
        use rayon::prelude::*;
        Ok(tasks
            .par_iter()
            .map(|l| {
                let p: Params<f64> = Params::new(&l.phys, &l.opt);
                let speeds: Vec<Speed<f64>> = l
                    .speeds
                    .iter()
                    .map(|&rpm| Speed::new(rpm, l.phys.teeth_pinion, sim.dt, 1))
                    .collect();
                let mut st = Rk45::new(&p, sim.dt, rtol);
                let (points, end) = run_lane_observed(
                    &p,
                    &speeds,
                    Window {
                        discard: sim.discard,
                        average: sim.average,
                    },
                    &sim.diag,
                    &mut st,
                    l.init,
                    None,
                );
                let diverged = points
                    .iter()
                    .any(|pt| pt.m.status == crate::observe::moments::STATUS_DIVERGED);
                TaskOut {
                    points,
                    end: (!diverged).then_some(end),
                }
            })
            .collect())
    }
}

/// `refine` with the rounds integrated by `round`.
pub fn refine_with(
    seeds: &[Seed],
    sim: &Simulation,
    newton: &Newton,
    stop: &(dyn Fn() -> bool + Sync),
    round: &mut Round,
) -> Result<Vec<Orbit>> {
    if sim.stepping != Stepping::MeshLocked {
        bail!(
            "periodic orbits need stepping = \"mesh-locked\": the map is taken at ψ = 0, a step boundary only when the steps are locked to the mesh cycle"
        );
    }
    let mut orbits: Vec<Orbit> = seeds
        .iter()
        .map(|s| Orbit {
            x: s.x,
            residual: f64::INFINITY,
            iterations: 0,
            converged: false,
            multipliers: [[f64::NAN; 2]; 2],
            jacobian: [[f64::NAN; 2]; 2],
            period: s.period,
            mesh_period: mesh_period(&s.lane, s.lane.speeds[0]),
            points: vec![],
        })
        .collect();
    let mut active: Vec<usize> = (0..seeds.len()).filter(|&i| seeds[i].period > 0).collect();
    // per orbit: the last accepted iterate (x, |F|, J) and the Newton step
    // taken from it, and the halvings of that step so far
    let mut accepted: Vec<Option<Accepted>> = vec![None; seeds.len()];
    let mut halvings = vec![0u32; seeds.len()];
    let max_rounds = (newton.max_iterations + 1) * (MAX_HALVINGS + 1);
    for _ in 0..max_rounds {
        if active.is_empty() {
            break;
        }
        // (window, ring) → the orbits integrated with it
        let mut groups: BTreeMap<(u32, u32), Vec<usize>> = BTreeMap::new();
        for &i in &active {
            let s = &seeds[i];
            let w = window(&s.lane, s.lane.speeds[0], s.period, sim.dt);
            groups.entry((w, s.period + 3)).or_default().push(i);
        }
        let mut next = vec![];
        for ((w, ring), idx) in groups {
            let round_sim = Simulation {
                discard: 0,
                average: w,
                diag: Diagnostics {
                    poincare_points: ring,
                    ..Diagnostics::none()
                },
                ..sim.clone()
            };
            let mut tasks = Vec::with_capacity(COMPANIONS * idx.len());
            for &i in &idx {
                let s = &seeds[i];
                let o = &orbits[i];
                let wn = s.lane.phys.derived().omega_n;
                let sc = newton.at(o.x, wn);
                let (de, dv) = (sc.de, sc.dv);
                for d in [[0.0, 0.0], [de, 0.0], [-de, 0.0], [0.0, dv], [0.0, -dv]] {
                    tasks.push(Lane {
                        speeds: vec![s.lane.speeds[0]],
                        direction: None,
                        init: Start {
                            e: newton.start(o.x[0] + d[0]),
                            v: newton.start(o.x[1] + d[1]),
                            psi: 0,
                            frac: 0,
                            cycles: 0,
                        },
                        ..s.lane.clone()
                    });
                }
            }
            if stop() {
                return Err(crate::stop::Interrupted.into());
            }
            let out = round(&tasks, &round_sim)?;
            for (k, &i) in idx.iter().enumerate() {
                let n = seeds[i].period as usize;
                let maps: Option<Vec<[f64; 2]>> = (0..COMPANIONS)
                    .map(|c| {
                        let t = &out[COMPANIONS * k + c];
                        t.end?;
                        t.points.first()?.sections.get(n - 1).copied()
                    })
                    .collect();
                let o = &mut orbits[i];
                let Some(y) = maps else {
                    // a task diverged or passed ψ = 0 too few times: a
                    // step too long, halved as one that raised |F|, else
                    // the orbit has failed
                    if let Some(a) = &accepted[i] {
                        if a.retry_halved(o, &mut halvings[i]) {
                            next.push(i);
                            continue;
                        }
                        o.x = a.x;
                    }
                    o.converged = false;
                    continue;
                };
                let wn = seeds[i].lane.phys.derived().omega_n;
                let sc = newton.at(o.x, wn);
                // from the start the map saw (f32: rounded), and divided
                // by the offsets as applied, not as asked
                let x0 = [newton.start(o.x[0]), newton.start(o.x[1])];
                let f = [y[0][0] - x0[0], y[0][1] - x0[1]];
                let de2 = newton.start(o.x[0] + sc.de) - newton.start(o.x[0] - sc.de);
                let dv2 = newton.start(o.x[1] + sc.dv) - newton.start(o.x[1] - sc.dv);
                let j = [
                    [(y[1][0] - y[2][0]) / de2, (y[3][0] - y[4][0]) / dv2],
                    [(y[1][1] - y[2][1]) / de2, (y[3][1] - y[4][1]) / dv2],
                ];
                let residual = f[0].hypot(f[1] / wn);
                if residual <= sc.tolerance {
                    o.points = out[COMPANIONS * k].points[0].sections[..n].to_vec();
                    o.residual = residual;
                    o.jacobian = j;
                    o.multipliers = eigenvalues(j);
                    o.converged = true;
                    continue;
                }
                // backtracking: a step that did not lower |F| is halved
                // (an undamped step from between two attractors can leave
                // for a far part of the map, where the impacts differ)
                if let Some(a) = accepted[i].as_ref().filter(|a| !(residual < a.residual))
                    && a.retry_halved(o, &mut halvings[i])
                {
                    next.push(i);
                    continue;
                }
                o.residual = residual;
                o.jacobian = j;
                o.multipliers = eigenvalues(j);
                if o.iterations == newton.max_iterations {
                    continue;
                }
                // (J − I) Δ = −F
                let (a, b, c, d) = (j[0][0] - 1.0, j[0][1], j[1][0], j[1][1] - 1.0);
                let det = a * d - b * c;
                if !(det.abs() > 0.0) || !det.is_finite() {
                    continue;
                }
                let dx = [(-f[0] * d + f[1] * b) / det, (f[0] * c - f[1] * a) / det];
                accepted[i] = Some(Accepted {
                    x: o.x,
                    residual,
                    jacobian: j,
                    step: dx,
                });
                halvings[i] = 0;
                o.x = [o.x[0] + dx[0], o.x[1] + dx[1]];
                o.iterations += 1;
                next.push(i);
            }
        }
        active = next;
    }
    Ok(orbits)
}

/// Two refined orbits' points are the same to within this, whatever their
/// bounds: above the maps' rounding (f32: ~1e-10 m), far below what parts
/// distinct orbits.
pub const REPEAT_FLOOR: f64 = 1e-9;

/// Within what the points of `a` (and of `b`, a shorter orbit refined from
/// it) are the same: four times their error bounds, at least
/// `REPEAT_FLOOR`.
fn repeat_tolerance(a: &Orbit, b: Option<&Orbit>, omega_n: f64) -> f64 {
    let e = a.error(omega_n) + b.map_or(0.0, |b| b.error(omega_n));
    (4.0 * e).max(REPEAT_FLOOR)
}

/// The orbit's own period: the smallest divisor d of its period with which
/// its points repeat within their bounds (`repeat_tolerance`), its period
/// where none does or it did not converge. (Before the bounds were capped, a
/// tolerance of 4 r / (1 − |μ1|) took any period-N orbit with |μ1| ≥ 1, or
/// with μ1 near +1, for period 1.)
pub fn own_period(o: &Orbit, omega_n: f64) -> u32 {
    let n = o.points.len();
    if !o.converged || n != o.period as usize {
        return o.period;
    }
    let tol = repeat_tolerance(o, None, omega_n);
    crate::observe::poincare::repeat_divisor(&o.points, n, 1.0 / omega_n, tol) as u32
}

/// Whether the shorter orbit `b`, refined from `a`'s last point, is `a`:
/// its points, repeated, are `a`'s within both orbits' bounds. (A period-2
/// orbit just past its doubling, re-refined as period 1, converges to the
/// unstable period-1 orbit between its two points.)
pub fn coincide(a: &Orbit, b: &Orbit, omega_n: f64) -> bool {
    let d = b.points.len();
    if d == 0 || !a.points.len().is_multiple_of(d) {
        return false;
    }
    let tol = repeat_tolerance(a, Some(b), omega_n);
    a.points.iter().enumerate().all(|(i, x)| {
        let y = b.points[i % d];
        (x[0] - y[0]).abs().max((x[1] - y[1]).abs() / omega_n) <= tol
    })
}

/// The pass a run with `[diagnostics] orbits` gives its blocks' rows
/// (`refine_rows`), None without.
pub fn post_for(sim: &Simulation) -> Option<crate::engine::Post<'static>> {
    sim.diag
        .orbits
        .then_some(&refine_rows as crate::engine::Post)
}

/// The census's settle round: a member whose window found no period gets a
/// second window from where the first ended (its state and phase, on the
/// seam), and is grouped by that one. Lanes of one speed only (a census's).
fn settle(
    lanes: &[Lane],
    rows: &mut [Vec<Row>],
    ends: &[Option<Start<f64>>],
    sim: &Simulation,
    gpu: Option<(&Gpu, &Kernels)>,
    stop: &(dyn Fn() -> bool + Sync),
) -> Result<()> {
    let again: Vec<usize> = (0..lanes.len())
        .filter(|&j| {
            lanes[j].speeds.len() == 1
                && rows[j]
                    .first()
                    .is_some_and(|r| r.status == Status::Ok && r.diag.period == 0)
                && ends.get(j).copied().flatten().is_some()
        })
        .collect();
    if again.is_empty() {
        return Ok(());
    }
    let tasks: Vec<Lane> = again
        .iter()
        .map(|&j| Lane {
            init: ends[j].expect("filtered"),
            ..lanes[j].clone()
        })
        .collect();
    let out = integrate(&tasks, sim, gpu, &|_, _| {}, stop)?;
    let f32_rows = crate::engine::Arithmetic::of(gpu.is_some(), sim.precision).is_f32();
    for ((&j, t), l) in again.iter().zip(out.tasks).zip(&tasks) {
        rows[j] = crate::engine::to_rows(l, t.points, sim, f32_rows)?;
    }
    Ok(())
}

/// `[diagnostics] orbits`: refines the orbit of every row whose section
/// found a period, seeded by its last section point, on the run's backend
/// and under its stepping (an `engine::Post`). Each such row gets its
/// `OrbitCells`; the section points its seed came from are dropped again
/// unless the run keeps them.
pub fn refine_rows(
    lanes: &[Lane],
    rows: &mut [Vec<Row>],
    ends: &[Option<Start<f64>>],
    sim: &Simulation,
    gpu: Option<(&Gpu, &Kernels)>,
    stop: &(dyn Fn() -> bool + Sync),
) -> Result<()> {
    if sim.keep_orbit {
        settle(lanes, rows, ends, sim, gpu, stop)?;
    }
    let mut seeds = vec![];
    let mut at = vec![];
    for (j, (lane, lane_rows)) in lanes.iter().zip(rows.iter()).enumerate() {
        for (k, row) in lane_rows.iter().enumerate() {
            let d = &row.diag;
            // a window that had not settled (no period) and is not
            // chaotic: its period-1 orbit is tried, kept where it
            // converges stable
            let unsettled = d.period == 0
                && d.lyapunov
                    .is_none_or(|l| l <= crate::observe::lyapunov::CHAOS_THRESHOLD);
            if row.status != Status::Ok || (d.period == 0 && !unsettled) {
                continue;
            }
            let Some(&x) = d.sections.last() else {
                continue;
            };
            seeds.push(Seed {
                lane: Lane {
                    speeds: vec![lane.speeds[k]],
                    ..lane.clone()
                },
                x,
                period: d.period.max(1),
            });
            at.push((j, k));
        }
    }
    let f32_maps = crate::engine::Arithmetic::of(gpu.is_some(), sim.precision).is_f32();
    let newton = Newton::for_precision(f32_maps);
    let mut orbits = refine(&seeds, sim, gpu, &newton, stop)?;
    // a window's section can take a period-1 orbit that is still settling
    // for a period-3 one (f32, 2700 rpm, a short window): a converged
    // orbit whose points repeat with a divisor d of N is refined again as
    // period d, so its multipliers are its own map's
    let mut shorter = vec![];
    let mut again = vec![];
    for (i, o) in orbits.iter().enumerate() {
        let d = own_period(o, seeds[i].lane.phys.derived().omega_n);
        if d < o.period {
            shorter.push(i);
            again.push(Seed {
                x: o.x,
                period: d,
                ..seeds[i].clone()
            });
        }
    }
    if !again.is_empty() {
        let redone = refine(&again, sim, gpu, &newton, stop)?;
        for (i, o) in shorter.into_iter().zip(redone) {
            let wn = seeds[i].lane.phys.derived().omega_n;
            if o.converged && coincide(&orbits[i], &o, wn) {
                orbits[i] = o;
            }
        }
    }
    for ((j, k), (o, s)) in at.into_iter().zip(orbits.iter().zip(&seeds)) {
        // (the seed's lane; its period may have come down above)
        let dte_static = s.lane.phys.derived().dte_static;
        if rows[j][k].diag.period == 0 && !(o.converged && o.stable()) {
            continue;
        }
        // the census tells attractors apart by their orbits: the refined
        // one's points in place of the window's
        if sim.keep_orbit && o.converged && o.points.len() == o.period as usize {
            rows[j][k].diag.sections = o.points.clone();
        }
        rows[j][k].diag.orbit = Some(OrbitCells {
            dte: o.x[0] + dte_static,
            rate: o.x[1],
            residual: o.residual,
            iterations: o.iterations,
            converged: o.converged,
            multipliers: o.multipliers,
            floquet: o.floquet_exponent(),
            period: o.period,
        });
    }
    if !sim.keep_sections {
        for r in rows.iter_mut().flatten() {
            // what the run keeps: with the census an orbit's points, else
            // nothing (an unsettled row's seed goes either way)
            if !sim.keep_orbit || (r.diag.period == 0 && r.diag.orbit.is_none()) {
                r.diag.sections.clear();
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eigenvalues_of_known_matrices() {
        let e = eigenvalues([[0.5, 0.0], [0.0, -2.0]]);
        assert_eq!(e, [[-2.0, 0.0], [0.5, 0.0]]);
        // a rotation by 90° scaled by 0.5: ±0.5 i
        let e = eigenvalues([[0.0, -0.5], [0.5, 0.0]]);
        assert_eq!(e, [[0.0, 0.5], [0.0, -0.5]]);
        // a small root from the product, not a difference of near-equal
        // numbers
        let e = eigenvalues([[1e8, 1.0], [1.0, 1e-8]]);
        assert_eq!(e[1][0], (1e8 * 1e-8 - 1.0) / e[0][0]);
    }
}
