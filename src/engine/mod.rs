//! Runs lanes on a backend: groups them by substeps, batches them to the
//! device's limits, and turns the kernel's (or the CPU twin's) observer
//! outputs into f64 rows with a status.
//!
//! `plan` (substeps, speed tables, shapes), `cpu` (the twin), `gpu_path`
//! (batches and dispatches), `backend` (auto's choice); this file: the rows
//! and their status, and the resumable loop over blocks that uses them.

mod arithmetic;
mod backend;
mod cpu;
mod gpu_path;
mod plan;
mod task;

pub use arithmetic::Arithmetic;
pub use backend::{auto_by_work, open_backend};
pub use cpu::{run_cpu, run_cpu_each};
pub use gpu_path::{Kernels, layout, run_gpu};
pub use plan::{
    estimate_steps, lane_cuts, lane_speeds, loop_shape, plan_substeps, validate_chunk, worst_shape,
};
pub use task::{Integrated, TaskOut, integrate, integrate_orbit_windows};

use crate::config::{Precision, Simulation};
use crate::gpu::shader::LoopShape;
use crate::gpu::{self, AdapterDesc, Gpu, Kernel};
use crate::model::{Params, Real, Speed};
use crate::observe::moments::{Metrics, STATUS_DIVERGED, STATUS_NOT_RUN};
use crate::observe::poincare;
use crate::schedule::Lane;
use crate::schedule::substeps::{Bound, bound, choose};
use crate::solver::{Point, Start, Window, run_lane_stoppable};
use crate::stepping::{self, ContactEvents, Stepping, cuts};
use anyhow::{Result, bail};
use rayon::prelude::*;
use std::collections::{BTreeMap, HashMap};
use std::sync::Mutex;
use std::time::Instant;

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Backend {
    /// the GPU when an adapter exists, else the CPU with a warning
    Auto,
    Gpu,
    Cpu,
}
/// Row status as written to the CSV.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Status {
    Ok,
    /// diverged at this operating point
    Diverged,
    /// not run: the lane diverged at an earlier speed
    Skipped,
}
impl Status {
    pub fn name(self) -> &'static str {
        match self {
            Status::Ok => "ok",
            Status::Diverged => "diverged",
            Status::Skipped => "skipped",
        }
    }
}
/// The diagnostics of one row beyond the moments (`[diagnostics]`).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Diag {
    /// smallest n with which the kept section points repeat, 0: none
    pub period: u32,
    /// max - min of the kept section DTE values (m)
    pub spread: f64,
    /// amp_k per order (m)
    pub amps: Vec<f64>,
    /// the largest Lyapunov exponent (1/s), with `[diagnostics] lyapunov`
    pub lyapunov: Option<f64>,
    /// the enabled plug-in observers' columns (`observe::plugins`)
    pub extra: Vec<f64>,
    /// the kept section points, oldest first (deviation e, rate), when the
    /// run keeps them (`Simulation::keep_sections`)
    pub sections: Vec<[f64; 2]>,
    /// the periodic orbit refined by shooting (`[diagnostics] orbits`,
    /// `orbit::refine_rows`), where the section found a period
    pub orbit: Option<OrbitCells>,
}
/// A row's periodic orbit, refined by Newton on its N-cycle map at ψ = 0.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OrbitCells {
    /// the fixed point: DTE (m, not its deviation) and its rate (m/s); the
    /// last iterate where Newton did not converge
    pub dte: f64,
    pub rate: f64,
    /// |P_N(x) − x| (m, the rate as v/ω_n)
    pub residual: f64,
    pub iterations: u32,
    pub converged: bool,
    /// the Floquet multipliers (re, im), |μ1| ≥ |μ2|
    pub multipliers: [[f64; 2]; 2],
    /// ln|μ1| / (N·T_m) (1/s)
    pub floquet: f64,
    /// N: the section's period, or 1 for a row whose window had not
    /// settled (its `period` 0) and whose period-1 orbit converged
    pub period: u32,
}
impl OrbitCells {
    /// |μ1|
    pub fn leading(&self) -> f64 {
        self.multipliers[0][0].hypot(self.multipliers[0][1])
    }
    /// Converged, and inside the unit circle: an orbit a window can be on.
    pub fn stable(&self) -> bool {
        self.converged && self.leading() < 1.0
    }
    /// The period the row's motion has by its orbit: N where it is stable,
    /// none (0) where it is not or did not converge.
    pub fn motion_period(&self) -> u32 {
        if self.stable() { self.period } else { 0 }
    }
}
#[derive(Clone, Debug)]
pub struct Row {
    pub m: Metrics<f64>,
    pub status: Status,
    pub diag: Diag,
}
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SubstepGroup {
    pub substeps: u32,
    pub lanes: usize,
    /// dt·|λ| at one substep: worst lane of the group
    pub bound: (f64, f64),
    pub reason: String,
}
#[derive(Clone, Debug, serde::Serialize)]
pub struct RunInfo {
    pub backend: String,
    pub adapter: Option<AdapterDesc>,
    pub precision: Arithmetic,
    pub substeps: Vec<SubstepGroup>,
    pub warnings: Vec<String>,
    /// from the compiled pipeline to the last row (the compile excluded)
    pub wall_s: f64,
    /// building the GPU pipelines (a cache hit after the first run)
    pub compile_s: f64,
    /// why `--backend auto` chose this backend
    pub backend_choice: Option<String>,
    /// RK4 steps over all instances (samples x substeps)
    pub instance_steps: u64,
    pub instance_steps_per_s: f64,
    pub samples_per_s: f64,
    pub chunk_samples: Vec<u32>,
    /// over the lanes this run integrated: steps (of instances or their
    /// shadows) that met more contact transitions than
    /// `stepping::events::CROSSING_CAP` and were finished stepped, and legs
    /// of no time (none is made: a check)
    #[serde(flatten)]
    pub legs: crate::stepping::events::LegCounts,
    /// contact events located: the closing line says what the legs counted
    pub located: bool,
}
impl RunInfo {
    /// The rows' reals were computed in f32 (on the GPU at `precision =
    /// "f32"`): what the writers round them as.
    pub fn rows_f32(&self) -> bool {
        self.precision.is_f32()
    }

    /// "on <adapter> (<precision>) in <t> s, <r> instance-steps/s", for the
    /// CLI's closing line; with contact events located, what a reader needs
    /// to trust the scheme: the steps finished stepped (the crossing cap)
    /// and the legs of no time (none is made).
    pub fn summary(&self) -> String {
        format!(
            "on {} ({}) in {:.2} s, {:.3e} instance-steps/s{}{}",
            self.adapter
                .as_ref()
                .map(|a| a.name.as_str())
                .unwrap_or("CPU"),
            self.precision.label(),
            self.wall_s,
            self.instance_steps_per_s,
            if self.located {
                format!(
                    ", {} capped steps, {} zero-time legs",
                    self.legs.capped_steps, self.legs.zero_time_legs
                )
            } else {
                String::new()
            },
            self.backend_choice
                .as_ref()
                .map(|w| format!(" [{w}]"))
                .unwrap_or_default()
        )
    }
}
pub struct Outcome {
    /// one row per speed of each lane, lanes in order
    pub rows: Vec<Vec<Row>>,
    pub info: RunInfo,
}
/// Progress in samples (summed over lanes).
pub type Progress<'a> = &'a (dyn Fn(u64, u64) + Sync);
fn total_steps(lanes: &[Lane], substeps: &[u32], sim: &Simulation) -> (u64, u64) {
    let per = sim.samples_per_point();
    let samples: u64 = lanes.iter().map(|l| l.speeds.len() as u64 * per).sum();
    let steps: u64 = lanes
        .iter()
        .zip(substeps)
        .map(|(l, &n)| l.speeds.len() as u64 * per * n as u64)
        .sum();
    (samples, steps)
}
/// One lane's points to rows: rows after a divergence are skipped; a row
/// left unrun without one means the kernel was cut short. The period and
/// spread come from the kept section points, the same code for every
/// backend, with the floor of the precision they were computed in.
pub(crate) fn to_rows(
    lane: &Lane,
    pts: Vec<Point<f64>>,
    sim: &Simulation,
    f32_precision: bool,
) -> Result<Vec<Row>> {
    let mut dead = false;
    let omega_n = lane.phys.derived().omega_n;
    let floor = poincare::period_floor(f32_precision, sim.contact_events == ContactEvents::Located);
    pts.into_iter()
        .map(|pt| {
            let m = pt.m;
            let status = if dead {
                Status::Skipped
            } else if m.status == STATUS_DIVERGED {
                dead = true;
                Status::Diverged
            } else if m.status == STATUS_NOT_RUN {
                bail!("an instance did not finish its samples: the driver cut the kernel short (loop cap?); this is a bug, please report it")
            } else {
                Status::Ok
            };
            let mut diag = Diag {
                amps: pt.amps,
                extra: pt.extra,
                lyapunov: pt.lyap.map(|s| s / (sim.average as f64 * sim.dt)),
                ..Diag::default()
            };
            if sim.diag.poincare_points > 0 {
                (diag.period, diag.spread) = poincare::classify(&pt.sections, omega_n, floor);
                if sim.keep_sections {
                    diag.sections = pt.sections;
                } else if sim.diag.orbits && diag.period == 0 && !pt.sections.is_empty() {
                    // the seed of an unsettled row's period-1 orbit
                    diag.sections = pt.sections[pt.sections.len() - 1..].to_vec();
                } else if (sim.keep_orbit || sim.diag.orbits) && diag.period > 0 {
                    // (the orbits' seeds: `orbit::refine_rows` clears them
                    // again unless the run keeps them)
                    let p = diag.period as usize;
                    diag.sections = pt.sections[pt.sections.len() - p..].to_vec();
                }
            }
            Ok(Row { m, status, diag })
        })
        .collect()
}
fn widen<R: Real>(m: &Metrics<R>) -> Metrics<f64> {
    Metrics::from_reals(m.reals().map(|x| x.f64()), m.status, m.diverged_sample)
}
/// What sees the lanes as they finish: the checkpoint each lane (as soon as
/// it is done), the streamed output each block (in lane order, once the
/// block is whole).
pub trait LaneSink: Send {
    fn lane(&mut self, i: usize, rows: &[Row]) -> Result<()>;
    /// A block finished: its lanes (ascending) and their rows.
    fn block(&mut self, _lanes: &[usize], _rows: &[&[Row]]) -> Result<()> {
        Ok(())
    }
}
impl<F: FnMut(usize, &[Row]) -> Result<()> + Send> LaneSink for F {
    fn lane(&mut self, i: usize, rows: &[Row]) -> Result<()> {
        self(i, rows)
    }
}
/// Resumable execution: lanes already done (from a checkpoint) are skipped,
/// the rest run in blocks of `block` lanes, and `sink` sees each finished
/// lane's rows. Without `keep_rows` the outcome holds no rows (the sink
/// took them: a streamed million-lane grid holds one block). `warn` hears
/// each warning when it arises (the substeps' before the run, the
/// crossing cap's after it), for the caller to show where the run is
/// watched; they are in `RunInfo::warnings` too.
pub struct Resumable<'a> {
    pub done: HashMap<usize, Vec<Row>>,
    pub block: usize,
    pub sink: &'a mut dyn LaneSink,
    pub keep_rows: bool,
    pub warn: &'a dyn Fn(&str),
    /// what a block's rows go through before the sinks see them (the
    /// orbits' refinement, `orbit::refine_rows`, which the engine does not
    /// know of): the block's lanes, their rows, the run, the backend
    pub post: Option<Post<'a>>,
}
/// A lane's rows and where it ended, for a pass over its block.
type Finished = (Vec<Row>, Option<Start<f64>>);
/// A pass over a block's finished rows on the run's backend: the block's
/// lanes, their rows, where each lane ended (None: it diverged), the run.
pub type Post<'a> = &'a (
        dyn Fn(
    &[Lane],
    &mut [Vec<Row>],
    &[Option<Start<f64>>],
    &Simulation,
    Option<(&Gpu, &Kernels)>,
    &(dyn Fn() -> bool + Sync),
) -> Result<()>
            + Sync
    );
/// Runs lanes end to end and reports how; the warnings only in the
/// outcome's `RunInfo`.
pub fn execute(
    lanes: &[Lane],
    sim: &Simulation,
    gpu: Option<&Gpu>,
    progress: Progress,
    stop: &(dyn Fn() -> bool + Sync),
) -> Result<Outcome> {
    execute_warned(lanes, sim, gpu, progress, stop, &|_| {})
}
/// `execute`, telling `warn` each warning as it arises.
pub fn execute_warned(
    lanes: &[Lane],
    sim: &Simulation,
    gpu: Option<&Gpu>,
    progress: Progress,
    stop: &(dyn Fn() -> bool + Sync),
    warn: &dyn Fn(&str),
) -> Result<Outcome> {
    execute_posted(lanes, sim, gpu, progress, stop, warn, None)
}
/// `execute_warned` with `post` run over each block's rows before they are
/// kept (`orbit::post_for`).
pub fn execute_posted(
    lanes: &[Lane],
    sim: &Simulation,
    gpu: Option<&Gpu>,
    progress: Progress,
    stop: &(dyn Fn() -> bool + Sync),
    warn: &dyn Fn(&str),
    post: Option<Post>,
) -> Result<Outcome> {
    let mut sink = |_: usize, _: &[Row]| Ok(());
    let r = Resumable {
        done: HashMap::new(),
        block: usize::MAX,
        sink: &mut sink,
        keep_rows: true,
        warn,
        post,
    };
    execute_resumable(lanes, sim, gpu, progress, stop, r)
}
/// Runs the lanes not done yet, block by block, each block's rows to the
/// sinks (and through the pass, when there is one) as it finishes.
pub fn execute_resumable(
    lanes: &[Lane],
    sim: &Simulation,
    gpu: Option<&Gpu>,
    progress: Progress,
    stop: &(dyn Fn() -> bool + Sync),
    mut res: Resumable,
) -> Result<Outcome> {
    let (substeps, groups, mut warnings) = plan_substeps(lanes, sim);
    for w in &warnings {
        (res.warn)(w);
    }
    let t_compile = Instant::now();
    let kernels = match gpu {
        Some(g) => Some(Kernels::new(g, sim.precision)?),
        None => None,
    };
    let compile_s = t_compile.elapsed().as_secs_f64();
    let t0 = Instant::now();
    let mut tally = Tally::default();
    let per = sim.samples_per_point();
    let total: u64 = lanes.iter().map(|l| l.speeds.len() as u64 * per).sum();
    let mut rows: Vec<Option<Vec<Row>>> = (0..lanes.len()).map(|i| res.done.remove(&i)).collect();
    let mut base: u64 = lanes
        .iter()
        .zip(&rows)
        .filter(|(_, r)| r.is_some())
        .map(|(l, _)| l.speeds.len() as u64 * per)
        .sum();
    let todo: Vec<usize> = (0..lanes.len()).filter(|&i| rows[i].is_none()).collect();
    let (mut run_samples, mut run_steps) = (0u64, 0u64);
    for block in todo.chunks(res.block.max(1)) {
        if stop() {
            return Err(crate::stop::Interrupted.into());
        }
        let sub: Vec<Lane> = block.iter().map(|&i| lanes[i].clone()).collect();
        let block_samples: u64 = sub.iter().map(|l| l.speeds.len() as u64 * per).sum();
        let prog = |d: u64, _t: u64| progress(base + d.min(block_samples), total);
        let b = Block {
            at: block,
            lanes: sub,
            substeps: block.iter().map(|&i| substeps[i]).collect(),
            sim,
            prog: &prog,
            stop,
        };
        match (gpu, &kernels) {
            (Some(g), Some(k)) => gpu_block(&b, (g, k), &mut tally, &mut res, &mut rows)?,
            _ if res.post.is_some() => cpu_block_whole(&b, &mut tally, &mut res, &mut rows)?,
            _ => cpu_block_each(&b, &mut tally, &mut res, &mut rows)?,
        }
        let of_block: Vec<&[Row]> = block
            .iter()
            .map(|&i| rows[i].as_deref().expect("the block ran"))
            .collect();
        res.sink.block(block, &of_block)?;
        if !res.keep_rows {
            for &i in block {
                rows[i] = Some(Vec::new());
            }
        }
        let (s, st) = total_steps(&b.lanes, &b.substeps, sim);
        run_samples += s;
        run_steps += st;
        base += block_samples;
        progress(base, total);
    }
    let wall_s = t0.elapsed().as_secs_f64();
    if let Some(w) = capped_warning(&tally) {
        // said where the run is watched, not only in the manifest
        (res.warn)(&w);
        warnings.push(w);
    }
    let mut chunks = tally.chunks;
    chunks.dedup();
    Ok(Outcome {
        rows: rows
            .into_iter()
            .map(|r| r.expect("every lane ran"))
            .collect(),
        info: RunInfo {
            backend: if gpu.is_some() {
                "gpu".into()
            } else {
                "cpu".into()
            },
            adapter: gpu.map(|g| g.desc.clone()),
            precision: Arithmetic::of(gpu.is_some(), sim.precision),
            substeps: groups,
            warnings,
            wall_s,
            compile_s,
            backend_choice: None,
            instance_steps: run_steps,
            instance_steps_per_s: run_steps as f64 / wall_s.max(1e-9),
            samples_per_s: run_samples as f64 / wall_s.max(1e-9),
            chunk_samples: chunks,
            legs: tally.legs,
            located: sim.contact_events == ContactEvents::Located,
        },
    })
}

/// A block of lanes to run: where they are in the run, the lanes, their
/// substeps, and the run's settings, progress and stop.
struct Block<'b> {
    at: &'b [usize],
    lanes: Vec<Lane>,
    substeps: Vec<u32>,
    sim: &'b Simulation,
    prog: &'b (dyn Fn(u64, u64) + Sync),
    stop: &'b (dyn Fn() -> bool + Sync),
}

/// A block on the GPU: its rows through the pass, each lane to the sink.
fn gpu_block(
    b: &Block,
    (g, k): (&Gpu, &Kernels),
    tally: &mut Tally,
    res: &mut Resumable,
    rows: &mut [Option<Vec<Row>>],
) -> Result<()> {
    let ends_too = res.post.is_some();
    let raw = run_gpu(
        g,
        k,
        &b.lanes,
        &b.substeps,
        b.sim,
        b.prog,
        b.stop,
        tally,
        ends_too,
    )?;
    let f32_precision = Arithmetic::of(true, b.sim.precision).is_f32();
    let ends: Vec<Option<Start<f64>>> = raw.iter().map(|t| t.end).collect();
    let got = b
        .lanes
        .iter()
        .zip(raw)
        .map(|(l, t)| to_rows(l, t.points, b.sim, f32_precision))
        .collect::<Result<Vec<_>>>()?;
    keep_block(b, got, &ends, Some((g, k)), res, rows)
}

/// A block on the CPU that the pass needs whole: the lanes go to the
/// checkpoint after it (a kill mid-block loses the block).
fn cpu_block_whole(
    b: &Block,
    tally: &mut Tally,
    res: &mut Resumable,
    rows: &mut [Option<Vec<Row>>],
) -> Result<()> {
    let got = Mutex::new(vec![None; b.lanes.len()]);
    tally.legs += run_cpu_each(&b.lanes, &b.substeps, b.sim, b.prog, b.stop, &|j, t| {
        let end = t.end;
        let r = to_rows(&b.lanes[j], t.points, b.sim, false)?;
        got.lock().expect("no panic holds it")[j] = Some((r, end));
        Ok(())
    })?;
    let got: Option<Vec<Finished>> = got
        .into_inner()
        .expect("no panic holds it")
        .into_iter()
        .collect();
    let Some(got) = got else {
        return Err(crate::stop::Interrupted.into());
    };
    let (got, ends): (Vec<Vec<Row>>, Vec<Option<Start<f64>>>) = got.into_iter().unzip();
    keep_block(b, got, &ends, None, res, rows)
}

/// A whole block's rows through the pass (where the run has one), then
/// each lane to the sink and the run's rows.
fn keep_block(
    b: &Block,
    mut got: Vec<Vec<Row>>,
    ends: &[Option<Start<f64>>],
    gpu: Option<(&Gpu, &Kernels)>,
    res: &mut Resumable,
    rows: &mut [Option<Vec<Row>>],
) -> Result<()> {
    if let Some(post) = res.post {
        post(&b.lanes, &mut got, ends, b.sim, gpu, b.stop)?;
    }
    for (&i, r) in b.at.iter().zip(got) {
        res.sink.lane(i, &r)?;
        rows[i] = Some(r);
    }
    Ok(())
}

/// A block on the CPU with no pass: each finished lane into the
/// checkpoint at once (a kill mid-block loses only the lanes still
/// running).
fn cpu_block_each(
    b: &Block,
    tally: &mut Tally,
    res: &mut Resumable,
    rows: &mut [Option<Vec<Row>>],
) -> Result<()> {
    let kept = Mutex::new((&mut *res.sink, &mut *rows));
    tally.legs += run_cpu_each(&b.lanes, &b.substeps, b.sim, b.prog, b.stop, &|j, t| {
        let r = to_rows(&b.lanes[j], t.points, b.sim, false)?;
        let mut k = kept.lock().expect("no panic holds it");
        k.0.lane(b.at[j], &r)?;
        k.1[b.at[j]] = Some(r);
        Ok(())
    })?;
    if b.at.iter().any(|&i| rows[i].is_none()) {
        return Err(crate::stop::Interrupted.into());
    }
    Ok(())
}

/// The warning for steps that met more contact transitions than the cap
/// and were finished stepped, where any did.
fn capped_warning(tally: &Tally) -> Option<String> {
    (tally.legs.capped_steps > 0).then(|| {
        format!(
            "{} steps met more than {} contact transitions (chatter) and were finished stepped (contact_events = \"located\"); more substeps make them rarer",
            tally.legs.capped_steps,
            crate::stepping::events::CROSSING_CAP
        )
    })
}

/// What a command asks of a run beyond its config (`job::Job::asks`): the
/// config stays as the user's file gave it, and the run's settings carry
/// these.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Asks {
    /// every row's section points (`--poincare`, a sweep's bifurcation plot)
    pub sections: bool,
    /// a periodic row's orbit (the attractor census, basins)
    pub orbits: bool,
}

impl Asks {
    /// The run's settings: the config's simulation with these asks.
    pub fn apply(self, sim: &Simulation) -> Simulation {
        Simulation {
            keep_sections: self.sections,
            keep_orbit: self.orbits,
            ..sim.clone()
        }
    }
}

/// What the GPU path counts while it runs: the samples per dispatch of each
/// group, what the legs counted (steps that reached the crossing cap, legs
/// of no time).
#[derive(Clone, Debug, Default)]
pub struct Tally {
    pub chunks: Vec<u32>,
    pub legs: crate::stepping::events::LegCounts,
}
