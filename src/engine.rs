//! Runs lanes on a backend: groups them by substeps, batches them to the
//! device's limits, and turns the kernel's (or the CPU twin's) observer
//! outputs into f64 rows with a status.

use crate::config::{Precision, Simulation};
use crate::gpu::shader::LoopShape;
use crate::gpu::{self, AdapterDesc, Gpu, Kernel};
use crate::model::{Params, Real, Speed};
use crate::observe::moments::{Metrics, STATUS_DIVERGED, STATUS_NOT_RUN};
use crate::observe::poincare;
use crate::schedule::Lane;
use crate::schedule::substeps::{Bound, bound, choose};
use crate::solver::{Point, Start, Window, run_lane_observed};
use crate::stepping::{self, Stepping, cuts};
use anyhow::{Result, bail};
use rayon::prelude::*;
use std::collections::{BTreeMap, HashMap};
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};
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
    /// the kept section points, oldest first (deviation e, rate), when the
    /// run keeps them (`Simulation::keep_sections`)
    pub sections: Vec<[f64; 2]>,
}

#[derive(Clone, Debug)]
pub struct Row {
    pub m: Metrics<f64>,
    pub status: Status,
    pub diag: Diag,
}

#[derive(Clone, Debug, serde::Serialize)]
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
    pub precision: String,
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
}

impl RunInfo {
    /// "on <adapter> (<precision>) in <t> s, <r> instance-steps/s", for the
    /// CLI's closing line.
    pub fn summary(&self) -> String {
        format!(
            "on {} ({}) in {:.2} s, {:.3e} instance-steps/s{}",
            self.adapter
                .as_ref()
                .map(|a| a.name.as_str())
                .unwrap_or("CPU"),
            self.precision,
            self.wall_s,
            self.instance_steps_per_s,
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

/// Chooses substeps per lane and groups lanes by them.
pub fn plan_substeps(
    lanes: &[Lane],
    sim: &Simulation,
) -> (Vec<u32>, Vec<SubstepGroup>, Vec<String>) {
    let mut per_lane = Vec::with_capacity(lanes.len());
    let mut groups: BTreeMap<u32, (usize, Bound)> = BTreeMap::new();
    let mut warnings: Vec<String> = vec![];
    // the bound depends on the instance's parameters, not its speed: one
    // evaluation per distinct parameter set (a 1024 x 1024 speed-viscosity
    // map has 1024)
    let mut cache: HashMap<crate::model::params::PhysKey, Bound> = HashMap::new();
    for lane in lanes {
        let b = *cache
            .entry(lane.phys.key(&lane.opt))
            .or_insert_with(|| bound(&lane.phys, &lane.opt, sim.dt));
        let (n, warn) = choose(&b, sim.substeps);
        if let Some(w) = warn
            && !warnings.contains(&w)
            && warnings.len() < 20
        {
            warnings.push(w);
        }
        per_lane.push(n);
        let g = groups.entry(n).or_insert((0, b));
        g.0 += 1;
        if b.worst() > g.1.worst() {
            g.1 = b;
        }
    }
    let groups = groups
        .into_iter()
        .map(|(n, (count, b))| SubstepGroup {
            substeps: n,
            lanes: count,
            bound: (b.stiffness, b.damping),
            reason: format!(
                "{}: dt·sqrt(2k_pair/m_e) = {:.3}, dt·max(c, c_film)/m_e = {:.3} at one substep, {:.3} with {n}; RK4 limit {}",
                match sim.substeps {
                    crate::config::Substeps::Auto => format!("auto keeps dt_sub·|λ| <= {}", crate::schedule::substeps::AUTO_TARGET),
                    crate::config::Substeps::Fixed(_) => "fixed by the config".to_string(),
                },
                b.stiffness,
                b.damping,
                b.worst() / n as f64,
                crate::schedule::substeps::RK4_LIMIT
            ),
        })
        .collect();
    (per_lane, groups, warnings)
}

fn total_steps(lanes: &[Lane], substeps: &[u32], sim: &Simulation) -> (u64, u64) {
    let per = sim.discard as u64 + sim.average as u64;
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
fn to_rows(
    lane: &Lane,
    pts: Vec<Point<f64>>,
    sim: &Simulation,
    f32_precision: bool,
) -> Result<Vec<Row>> {
    let mut dead = false;
    let omega_n = lane.phys.derived().omega_n;
    let floor = poincare::period_floor(f32_precision);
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
                lyapunov: pt.lyap.map(|s| s / (sim.average as f64 * sim.dt)),
                ..Diag::default()
            };
            if sim.diag.poincare_points > 0 {
                (diag.period, diag.spread) = poincare::classify(&pt.sections, omega_n, floor);
                if sim.keep_sections {
                    diag.sections = pt.sections;
                } else if sim.keep_orbit && diag.period > 0 {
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

/// The speed table of a lane for a scheme: with the mesh-locked schedule of
/// the lane's cuts where it needs one.
pub fn lane_speeds<R: Real>(lane: &Lane, sim: &Simulation, substeps: u32) -> Vec<Speed<R>> {
    let cuts = lane_cuts(lane, sim.stepping);
    lane.speeds
        .iter()
        .map(|&r| {
            let s = Speed::new(r, lane.phys.teeth_pinion, sim.dt, substeps);
            match &cuts {
                Some(c) => s.with_cuts(c, substeps),
                None => s,
            }
        })
        .collect()
}

/// The cuts of a lane when its scheme is mesh-locked.
pub fn lane_cuts(lane: &Lane, stepping: Stepping) -> Option<cuts::Cuts> {
    (stepping == Stepping::MeshLocked)
        .then(|| cuts::cuts(&Params::<f64>::new(&lane.phys, &lane.opt)))
}

/// The loop shape of a lane's dispatches: its substeps and, mesh-locked,
/// the most cuts one sample interval of its speeds can hold.
pub fn loop_shape(lane: &Lane, sim: &Simulation, substeps: u32) -> LoopShape {
    LoopShape {
        substeps,
        mesh_cuts: lane_cuts(lane, sim.stepping).map(|c| {
            lane.speeds
                .iter()
                .map(|&r| {
                    let sp = Speed::<f64>::new(r, lane.phys.teeth_pinion, sim.dt, substeps);
                    c.most_in_window(sp.inc_whole as u64 + 1)
                })
                .max()
                .unwrap_or(0)
        }),
    }
}

/// The shape that bounds both.
fn worst_shape(a: LoopShape, b: LoopShape) -> LoopShape {
    LoopShape {
        substeps: a.substeps.max(b.substeps),
        mesh_cuts: match (a.mesh_cuts, b.mesh_cuts) {
            (Some(x), Some(y)) => Some(x.max(y)),
            (x, y) => x.or(y),
        },
    }
}

/// CPU path: f64 RK4 of the configured scheme with the chosen substeps,
/// lanes in parallel.
pub fn run_cpu(
    lanes: &[Lane],
    substeps: &[u32],
    sim: &Simulation,
    progress: Progress,
) -> Result<Vec<Vec<Point<f64>>>> {
    let out: Vec<Mutex<Vec<Point<f64>>>> = lanes.iter().map(|_| Mutex::default()).collect();
    run_cpu_each(lanes, substeps, sim, progress, &|| false, &|j, m| {
        *out[j].lock().expect("no panic holds it") = m;
        Ok(())
    })?;
    Ok(out
        .into_iter()
        .map(|m| m.into_inner().expect("no panic holds it"))
        .collect())
}

/// The CPU path lane by lane: `each(j, points)` as lane j finishes, so a
/// checkpoint keeps every finished lane; after `stop()` no further lane
/// starts (the CPU's chunk is a lane).
pub fn run_cpu_each(
    lanes: &[Lane],
    substeps: &[u32],
    sim: &Simulation,
    progress: Progress,
    stop: &(dyn Fn() -> bool + Sync),
    each: &(dyn Fn(usize, Vec<Point<f64>>) -> Result<()> + Sync),
) -> Result<()> {
    let done = AtomicU64::new(0);
    let per = sim.discard as u64 + sim.average as u64;
    let total: u64 = lanes.iter().map(|l| l.speeds.len() as u64 * per).sum();
    lanes
        .par_iter()
        .zip(substeps.par_iter())
        .enumerate()
        .try_for_each(|(j, (lane, &n))| {
            if stop() {
                return Ok(());
            }
            let p: Params<f64> = Params::new(&lane.phys, &lane.opt);
            let speeds: Vec<Speed<f64>> = lane_speeds(lane, sim, n);
            let win = Window {
                discard: sim.discard,
                average: sim.average,
            };
            let mut stepper = stepping::fixed::<f64>(sim.stepping, sim.dt, n);
            let (m, _) = run_lane_observed(
                &p,
                &speeds,
                win,
                &sim.diag,
                stepper.as_mut(),
                Start {
                    e: lane.init.e,
                    v: lane.init.v,
                    psi: lane.init.psi,
                },
                None,
            );
            let d = done.fetch_add(lane.speeds.len() as u64 * per, Ordering::Relaxed);
            progress(d + lane.speeds.len() as u64 * per, total);
            each(j, m)
        })
}

/// Lays lanes out for the kernel: per-lane Params with their speed-table
/// and output offsets; identical speed sequences (with the same cuts, when
/// mesh-locked) share table entries.
pub fn layout<R: Real>(
    lanes: &[&Lane],
    substeps: u32,
    sim: &Simulation,
) -> (Vec<Params<R>>, Vec<Speed<R>>, usize) {
    let mut params = Vec::with_capacity(lanes.len());
    let mut table: Vec<Speed<R>> = vec![];
    let mut seen: HashMap<(Vec<u64>, u64, Option<cuts::Cuts>), u32> = HashMap::new();
    let mut rows = 0usize;
    for lane in lanes {
        let key = (
            lane.speeds.iter().map(|s| s.to_bits()).collect::<Vec<_>>(),
            lane.phys.teeth_pinion.to_bits(),
            lane_cuts(lane, sim.stepping),
        );
        let first = *seen.entry(key).or_insert_with(|| {
            let f = table.len() as u32;
            table.extend(lane_speeds::<R>(lane, sim, substeps));
            f
        });
        let mut p: Params<R> = Params::new(&lane.phys, &lane.opt);
        p.speed_first = first;
        p.speed_count = lane.speeds.len() as u32;
        p.out_first = rows as u32;
        rows += lane.speeds.len();
        params.push(p);
    }
    (params, table, rows)
}

/// A batch's observer outputs, row by row, as points.
fn points_of<R: Real>(
    out: &gpu::BatchOut<R>,
    first: usize,
    count: usize,
    points: usize,
    orders: usize,
) -> Vec<Point<f64>> {
    (first..first + count)
        .map(|row| {
            let sections = if points > 0 {
                // `points` slots a row and a scratch slot (poincare.wgsl)
                let first = row * (points + 1);
                poincare::chronological(
                    &out.sections[first..first + points],
                    out.section_counts[row],
                )
            } else {
                vec![]
            };
            Point {
                m: widen(&out.metrics[row]),
                sections,
                amps: out.amps[row * orders..(row + 1) * orders]
                    .iter()
                    .map(|x| x.f64())
                    .collect(),
                lyap: out.lyap.get(row).map(|x| x.f64()),
            }
        })
        .collect()
}

#[allow(clippy::too_many_arguments)]
fn run_gpu_typed<R: Real>(
    gpu: &Gpu,
    kernel: &Kernel<R>,
    lanes: &[Lane],
    substeps: &[u32],
    sim: &Simulation,
    progress: Progress,
    stop: &(dyn Fn() -> bool + Sync),
    chunks: &mut Vec<u32>,
) -> Result<Vec<Vec<Point<f64>>>> {
    let mut out: Vec<Vec<Point<f64>>> = vec![vec![]; lanes.len()];
    let per = sim.discard as u64 + sim.average as u64;
    let total: u64 = lanes.iter().map(|l| l.speeds.len() as u64 * per).sum();
    let mut base = 0u64;
    // batches share substeps and model flags (a pipeline constant)
    let mut groups: BTreeMap<(u32, u32), Vec<usize>> = BTreeMap::new();
    for (i, &n) in substeps.iter().enumerate() {
        let flags = Params::<f64>::new(&lanes[i].phys, &lanes[i].opt).flags;
        groups.entry((n, flags)).or_default().push(i);
    }
    let points = sim.diag.poincare_points as usize;
    let orders = sim.diag.orders_m();
    let max_bind = gpu.limits.max_storage_buffer_binding_size as usize;
    let rsz = std::mem::size_of::<R>();
    // bytes per lane and per row of the largest buffer of each kind
    let lane_sizes = [
        std::mem::size_of::<gpu::layout::GpuState<R>>(),
        std::mem::size_of::<crate::observe::orders::OrderAcc<R>>()
            * crate::observe::orders::MAX_ORDERS
            * (!orders.is_empty()) as usize,
    ];
    let row_sizes = [
        std::mem::size_of::<Metrics<R>>(),
        2 * rsz * (points + 1),
        rsz * orders.len(),
        rsz,
    ];
    let spp = sim.discard + sim.average;
    for ((n, _flags), idx) in groups {
        let shape = idx
            .iter()
            .map(|&i| loop_shape(&lanes[i], sim, n))
            .reduce(worst_shape)
            .unwrap_or(gpu::shader::sample_locked(n));
        let cap = gpu::shader::max_chunk(shape, spp);
        if cap == 0 {
            bail!(
                "{n} substeps do not fit one dispatch under the software driver's loop cap; use fewer substeps"
            );
        }
        let chunk = sim.chunk_samples.unwrap_or(cap).min(spp.max(1));
        if chunk > cap && !gpu::shader::chunk_cap_bypassed() {
            bail!(
                "chunk_samples = {chunk} exceeds {cap}, the most that stays under the software driver's loop cap with {n} substeps ({})",
                sim.stepping.name()
            );
        }
        chunks.push(chunk);
        // batches that fit one storage binding each
        let mut start = 0;
        while start < idx.len() {
            let mut end = start;
            let mut rows = 0usize;
            while end < idx.len() {
                let r = lanes[idx[end]].speeds.len();
                let lanes_n = end - start + 1;
                if end > start
                    && (lane_sizes.iter().any(|s| lanes_n * s > max_bind)
                        || row_sizes.iter().any(|s| (rows + r) * s > max_bind)
                        || end - start >= 1 << 22)
                {
                    break;
                }
                rows += r;
                end += 1;
            }
            let batch: Vec<&Lane> = idx[start..end].iter().map(|&i| &lanes[i]).collect();
            let (params, speeds, rows) = layout::<R>(&batch, n, sim);
            let starts: Vec<(R, R, u32)> = batch
                .iter()
                .map(|l| (R::c(l.init.e), R::c(l.init.v), l.init.psi))
                .collect();
            let b = gpu::Batch {
                params: &params,
                speeds: &speeds,
                rows,
                discard: sim.discard,
                average: sim.average,
                substeps: n,
                chunk,
                shape,
                start: &starts,
                stepping: sim.stepping,
                points: points as u32,
                orders: &orders,
                lyapunov: sim
                    .diag
                    .lyapunov
                    .then(|| crate::observe::lyapunov::offset_bits(sim.diag.offset(!R::WIDE))),
            };
            let lanes_in = batch.len() as u64;
            let max_speeds = batch.iter().map(|l| l.speeds.len()).max().unwrap_or(0) as u64;
            let batch_total = lanes_in * max_speeds * per;
            let res = gpu::run_batch(
                gpu,
                kernel,
                &b,
                &mut |s| progress(base + (lanes_in * s).min(batch_total), total),
                stop,
            )?;
            base += batch_total;
            for (j, &i) in idx[start..end].iter().enumerate() {
                let p = &params[j];
                out[i] = points_of(
                    &res,
                    p.out_first as usize,
                    p.speed_count as usize,
                    points,
                    orders.len(),
                );
            }
            start = end;
        }
    }
    Ok(out)
}

/// The compiled kernel of the configured precision, built once per run.
pub enum Kernels {
    F32(Kernel<f32>),
    F64(Kernel<f64>),
}

impl Kernels {
    pub fn new(gpu: &Gpu, precision: Precision) -> Result<Self> {
        Ok(match precision {
            Precision::F32 => Kernels::F32(Kernel::new(gpu)?),
            Precision::F64 => Kernels::F64(Kernel::new(gpu)?),
        })
    }
}

/// GPU path in the configured precision.
#[allow(clippy::too_many_arguments)]
pub fn run_gpu(
    gpu: &Gpu,
    kernels: &Kernels,
    lanes: &[Lane],
    substeps: &[u32],
    sim: &Simulation,
    progress: Progress,
    stop: &(dyn Fn() -> bool + Sync),
    chunks: &mut Vec<u32>,
) -> Result<Vec<Vec<Point<f64>>>> {
    match kernels {
        Kernels::F32(k) => {
            run_gpu_typed::<f32>(gpu, k, lanes, substeps, sim, progress, stop, chunks)
        }
        Kernels::F64(k) => {
            run_gpu_typed::<f64>(gpu, k, lanes, substeps, sim, progress, stop, chunks)
        }
    }
}

/// Opens the GPU for a backend choice: Some(gpu), or None for the CPU path.
pub fn open_backend(
    backend: Backend,
    adapter: Option<&str>,
    precision: Precision,
) -> Result<Option<Gpu>> {
    let f64 = precision == Precision::F64;
    match backend {
        Backend::Cpu => Ok(None),
        Backend::Gpu => Ok(Some(Gpu::open(adapter, f64)?)),
        Backend::Auto => {
            if gpu::context::list().is_empty() {
                // what scripts/test.sh sets under CI=true: a machine that
                // must have an adapter fails rather than falls back
                if std::env::var("GEARLUBE_REQUIRE_GPU").is_ok_and(|v| v == "1") {
                    anyhow::bail!(
                        "no GPU adapter found and GEARLUBE_REQUIRE_GPU=1: not falling back to the CPU"
                    );
                }
                eprintln!(
                    "warning: no GPU adapter found; running on the CPU (f64 RK4). Use --backend gpu to require one."
                );
                Ok(None)
            } else {
                Ok(Some(Gpu::open(adapter, f64)?))
            }
        }
    }
}

/// The instance-steps lanes will take, their substeps planned on up to 64
/// of them evenly spread (the plan of a million lanes is not free).
pub fn estimate_steps(lanes: &[Lane], sim: &Simulation) -> u64 {
    if lanes.is_empty() {
        return 0;
    }
    let stride = lanes.len().div_ceil(64);
    let sample: Vec<Lane> = lanes.iter().step_by(stride).cloned().collect();
    let (subs, _, _) = plan_substeps(&sample, sim);
    let mean = subs.iter().map(|&n| n as f64).sum::<f64>() / subs.len() as f64;
    let per = sim.discard as u64 + sim.average as u64;
    let samples: u64 = lanes.iter().map(|l| l.speeds.len() as u64 * per).sum();
    (samples as f64 * mean) as u64
}

/// `--backend auto` with an adapter: the GPU when it would finish first.
/// Each side's time is start-up + instance-steps / rate. The rates are what
/// `gearlube-gpu bench` measured on the development machine for a software
/// adapter (lavapipe on 2 threads: 3e7 f32 and 2e7 f64 instance-steps/s at
/// 131k instances, start-up 0.3 s) and the CPU path (9e6 a thread), per
/// thread for both, since a software adapter runs on the same cores; for a
/// hardware GPU an assumption until `bench` has run on one (1e9 f32, 1e8
/// f64, start-up 0.5 s), each scaled down below the instances that fill the
/// device (4096 software, 65536 hardware) as the square root of the
/// fraction filled (lavapipe, measured: 3.7e6 at 64 instances, 1/8 of its
/// full rate).
/// GEARLUBE_REQUIRE_GPU=1 keeps the GPU. Returns the
/// choice and the reason the closing line and the manifest give.
pub fn auto_by_work(
    gpu: Gpu,
    instances: usize,
    steps: u64,
    precision: Precision,
) -> (Option<Gpu>, String) {
    if std::env::var("GEARLUBE_REQUIRE_GPU").is_ok_and(|v| v == "1") {
        return (Some(gpu), "GPU: GEARLUBE_REQUIRE_GPU=1".into());
    }
    let software = gpu.desc.device_type == "Cpu";
    // a software adapter runs on the same cores as the CPU path
    let threads = rayon::current_num_threads() as f64;
    let (rate, start) = match (software, precision) {
        (true, Precision::F32) => (1.5e7 * threads, 0.3),
        (true, Precision::F64) => (1e7 * threads, 0.3),
        (false, Precision::F32) => (1e9, 0.5),
        (false, Precision::F64) => (1e8, 0.5),
    };
    // fewer instances than fill the device run at a fraction of its rate
    let fill = if software { 4096.0 } else { 65536.0 };
    let rate = rate * (instances as f64 / fill).min(1.0).sqrt();
    let cpu_rate = 9e6 * threads;
    let t_gpu = start + steps as f64 / rate;
    let t_cpu = steps as f64 / cpu_rate;
    let why = format!(
        "{steps:.3e} instance-steps: about {t_gpu:.2} s on {} against {t_cpu:.2} s on the CPU",
        gpu.desc.name
    );
    if t_cpu < t_gpu {
        (None, format!("CPU (auto): {why}"))
    } else {
        (Some(gpu), format!("GPU (auto): {why}"))
    }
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
/// took them: a streamed million-lane grid holds one block).
pub struct Resumable<'a> {
    pub done: HashMap<usize, Vec<Row>>,
    pub block: usize,
    pub sink: &'a mut dyn LaneSink,
    pub keep_rows: bool,
}

/// Runs lanes end to end and reports how.
pub fn execute(
    lanes: &[Lane],
    sim: &Simulation,
    gpu: Option<&Gpu>,
    progress: Progress,
    stop: &(dyn Fn() -> bool + Sync),
) -> Result<Outcome> {
    let mut sink = |_: usize, _: &[Row]| Ok(());
    let r = Resumable {
        done: HashMap::new(),
        block: usize::MAX,
        sink: &mut sink,
        keep_rows: true,
    };
    execute_resumable(lanes, sim, gpu, progress, stop, r)
}

pub fn execute_resumable(
    lanes: &[Lane],
    sim: &Simulation,
    gpu: Option<&Gpu>,
    progress: Progress,
    stop: &(dyn Fn() -> bool + Sync),
    mut res: Resumable,
) -> Result<Outcome> {
    let (substeps, groups, warnings) = plan_substeps(lanes, sim);
    for w in &warnings {
        eprintln!("warning: {w}");
    }
    let t_compile = Instant::now();
    let kernels = match gpu {
        Some(g) => Some(Kernels::new(g, sim.precision)?),
        None => None,
    };
    let compile_s = t_compile.elapsed().as_secs_f64();
    let t0 = Instant::now();
    let mut chunks = vec![];
    let per = sim.discard as u64 + sim.average as u64;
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
        let subs: Vec<u32> = block.iter().map(|&i| substeps[i]).collect();
        let block_samples: u64 = sub.iter().map(|l| l.speeds.len() as u64 * per).sum();
        let prog = |d: u64, _t: u64| progress(base + d.min(block_samples), total);
        match (gpu, &kernels) {
            (Some(g), Some(k)) => {
                let raw = run_gpu(g, k, &sub, &subs, sim, &prog, stop, &mut chunks)?;
                let f32_precision = sim.precision == Precision::F32;
                for (j, (&i, pts)) in block.iter().zip(raw).enumerate() {
                    let r = to_rows(&sub[j], pts, sim, f32_precision)?;
                    res.sink.lane(i, &r)?;
                    rows[i] = Some(r);
                }
            }
            _ => {
                // each finished lane into the checkpoint at once: a kill
                // mid-block loses only the lanes still running
                let kept = Mutex::new((&mut *res.sink, &mut rows));
                run_cpu_each(&sub, &subs, sim, &prog, stop, &|j, pts| {
                    let r = to_rows(&sub[j], pts, sim, false)?;
                    let mut k = kept.lock().expect("no panic holds it");
                    k.0.lane(block[j], &r)?;
                    k.1[block[j]] = Some(r);
                    Ok(())
                })?;
                if block.iter().any(|&i| rows[i].is_none()) {
                    return Err(crate::stop::Interrupted.into());
                }
            }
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
        let (s, st) = total_steps(&sub, &subs, sim);
        run_samples += s;
        run_steps += st;
        base += block_samples;
        progress(base, total);
    }
    let wall_s = t0.elapsed().as_secs_f64();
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
            precision: match (gpu, sim.precision) {
                (None, _) => "f64 (CPU RK4)".into(),
                (Some(_), Precision::F32) => "f32".into(),
                (Some(_), Precision::F64) => "f64".into(),
            },
            substeps: groups,
            warnings,
            wall_s,
            compile_s,
            backend_choice: None,
            instance_steps: run_steps,
            instance_steps_per_s: run_steps as f64 / wall_s.max(1e-9),
            samples_per_s: run_samples as f64 / wall_s.max(1e-9),
            chunk_samples: chunks,
        },
    })
}
