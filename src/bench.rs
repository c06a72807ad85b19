//! `gearlube-gpu bench`: the throughput table on the user's own machine,
//! the same code as `benches/throughput.rs` and the README's tables.
//!
//! Each measurement integrates N instances of one model (the `Grid`: by
//! default η = 0.25 Pa s, speeds spread over 1000–7000 rpm; one RK4 step
//! per sample, half of S samples discarded) under one stepping scheme
//! through the engine, as `grid` does, and is repeated;
//! the pipelines are compiled by a warm-up run first and the engine's timer
//! excludes building them (`RunInfo::compile_s`). The CPU path (f64 RK4 on
//! all cores) runs min(N, 4096) instances: its cost per instance-step does
//! not depend on N, and a million would take minutes. Every N runs the
//! same S, so rates at different N compare (the README's old table gave the
//! larger N fewer samples, and the fixed cost of a run, spread over fewer
//! steps, looked like a GPU slowing down with N).
//!
//! Work per step: the floating-point operations of one RK4 step counted in
//! naga's IR of the kernel (`gpu::flops`), a range over the two sides of
//! its branches; GFLOP/s is reported at both ends.

use crate::config::{Precision, Simulation, Starts, Substeps};
use crate::engine::{self, Backend};
use crate::gpu::{AdapterDesc, Gpu, flops};
use crate::model::{Model, Options, Physical};
use crate::schedule::{Lane, starts};
use crate::stepping::{ContactEvents, Stepping};
use anyhow::Result;
use serde::Serialize;

/// The instances a measurement integrates.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Grid {
    /// η = 0.25 Pa s, speeds spread over 1000–7000 rpm, from static
    /// equilibrium (about a third of them separate)
    Spread,
    /// the attractor census's: points spread over 1500–7000 rpm and
    /// 0.02–5.2 Pa s (log), 32 starts each from the default box; the flanks
    /// impact in most
    Impacting,
    /// 3000–3300 rpm near 0.25 Pa s from static equilibrium: the flanks
    /// never part
    Contact,
}

impl Grid {
    pub fn name(self) -> &'static str {
        match self {
            Grid::Spread => "spread",
            Grid::Impacting => "impacting",
            Grid::Contact => "contact",
        }
    }
}

/// What to measure.
#[derive(Clone, Debug)]
pub struct Spec {
    pub models: Vec<Model>,
    pub instances: Vec<usize>,
    pub samples: u32,
    pub backend: Backend,
    /// GPU precisions (the CPU path is f64)
    pub precisions: Vec<Precision>,
    pub repeat: usize,
    pub adapter: Option<String>,
    pub stepping: Stepping,
    /// each measured in turn, so their ratio comes from one run
    pub events: Vec<ContactEvents>,
    pub grid: Grid,
    /// the workgroup size and whether a missing f64 is an error
    pub knobs: crate::knobs::Knobs,
}

impl Default for Spec {
    fn default() -> Self {
        Spec {
            models: vec![Model::DNF, Model::MWF],
            instances: vec![16_384, 131_072],
            samples: 2000,
            backend: Backend::Auto,
            precisions: vec![Precision::F32, Precision::F64],
            repeat: 3,
            adapter: None,
            stepping: Stepping::MeshLocked,
            events: vec![ContactEvents::Located],
            grid: Grid::Spread,
            knobs: crate::knobs::Knobs::default(),
        }
    }
}

/// The models and precisions a caller names, and its counts, checked: the
/// first name or count that is not one, as (which, the message).
pub fn parse_args(
    models: &[String],
    precisions: &[String],
    instances: &[usize],
    samples: u32,
) -> Result<(Vec<Model>, Vec<Precision>), (Arg, String)> {
    let models = models
        .iter()
        .map(|m| {
            Model::ALL
                .into_iter()
                .find(|x| x.name().eq_ignore_ascii_case(m))
                .ok_or_else(|| (Arg::Model, format!("{m:?}: one of DNF, DWF, MNF, MWF")))
        })
        .collect::<Result<Vec<_>, _>>()?;
    let precisions = precisions
        .iter()
        .map(|p| match p.as_str() {
            "f32" => Ok(Precision::F32),
            "f64" => Ok(Precision::F64),
            _ => Err((Arg::Precision, format!("{p:?}: f32 or f64"))),
        })
        .collect::<Result<Vec<_>, _>>()?;
    if let Some(n) = instances.iter().find(|&&n| n == 0) {
        return Err((Arg::Instances, format!("{n}: at least 1")));
    }
    if samples < 2 {
        return Err((Arg::Samples, format!("{samples}: at least 2")));
    }
    Ok((models, precisions))
}

/// Which argument of `parse_args` is wrong.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Arg {
    Model,
    Precision,
    Instances,
    Samples,
}

/// The instances the CPU path runs at most (see the module's comment).
pub const CPU_INSTANCES: usize = 4096;

/// One measured configuration.
#[derive(Clone, Debug, Serialize)]
pub struct Entry {
    pub model: String,
    pub stepping: String,
    pub contact_events: String,
    pub grid: String,
    pub instances: usize,
    pub samples: u32,
    pub backend: String,
    pub precision: String,
    /// instances actually run (the CPU path's are capped)
    pub instances_run: usize,
    pub repeats: usize,
    pub wall_s_min: f64,
    pub wall_s_median: f64,
    pub instance_steps: u64,
    /// instance-steps per second at the fastest repeat
    pub steps_per_s: f64,
    pub steps_per_s_median: f64,
    pub flops_per_step_min: u64,
    pub flops_per_step_max: u64,
    pub gflops_min: f64,
    pub gflops_max: f64,
    /// steps_per_s against the CPU path's for the same model, N and scheme
    pub vs_cpu: Option<f64>,
    /// wall time against the same measurement with contact events stepped,
    /// where both were measured
    pub vs_stepped: Option<f64>,
}

impl Entry {
    /// What was measured, as the CLI names it: "DNF spread mesh-locked
    /// located N=16384 gpu f32".
    pub fn label(&self) -> String {
        format!(
            "{} {} {} {} N={} {} {}",
            self.model,
            self.grid,
            self.stepping,
            self.contact_events,
            self.instances,
            self.backend,
            self.precision
        )
    }
}

#[derive(Clone, Debug, Serialize)]
pub struct Report {
    pub tool: &'static str,
    pub version: &'static str,
    pub adapter: Option<AdapterDesc>,
    pub cpu_threads: usize,
    pub cpu_instances_cap: usize,
    pub flops_method: &'static str,
    pub entries: Vec<Entry>,
}

pub const FLOPS_METHOD: &str = "float + - * / per component, fma 2, other float built-ins 1, in naga's IR of one RK4 step of the kernel (a leg: rk4_leg, 2 meshes, the forces at the new state, and with contact events located the crossing search); min/max over the sides of its branches";

/// The benchmark's lanes: N instances of `model` on `grid`.
pub fn lanes(model: Model, n: usize, grid: Grid) -> Vec<Lane> {
    let opt = Options {
        model,
        ..Default::default()
    };
    let lane = |phys: Physical, rpm: f64| Lane {
        phys,
        opt,
        speeds: vec![rpm],
        direction: None,
        ..Default::default()
    };
    let frac = |i: usize, m: usize| i as f64 / m.max(1) as f64;
    match grid {
        Grid::Spread => (0..n)
            .map(|i| lane(Physical::default(), 1000.0 + 6000.0 * frac(i, n)))
            .collect(),
        Grid::Contact => (0..n)
            .map(|i| {
                let phys = Physical {
                    viscosity: 0.25 + 0.01 * starts::halton(i as u64 + 1, 3),
                    ..Physical::default()
                };
                lane(phys, 3000.0 + 300.0 * frac(i, n))
            })
            .collect(),
        Grid::Impacting => {
            let k = 32;
            let points = n.div_ceil(k);
            let st = Starts {
                count: k as u32,
                seed: 1,
                ..Starts::default()
            };
            let mut out = Vec::with_capacity(points * k);
            for j in 0..points {
                let phys = Physical {
                    viscosity: 0.02 * (5.2f64 / 0.02).powf(starts::halton(j as u64 + 1, 3)),
                    ..Physical::default()
                };
                let rpm = 1500.0 + 5500.0 * starts::halton(j as u64 + 1, 2);
                for (s, init) in starts::initials(&st, &phys).into_iter().enumerate() {
                    out.push(Lane {
                        point: j,
                        start: s as u32,
                        init,
                        ..lane(phys.clone(), rpm)
                    });
                }
            }
            out.truncate(n);
            out
        }
    }
}

/// The simulation of a measurement: one substep a sample, except on the
/// impacting grid, whose high viscosities need more (as the census config
/// chooses them, `auto`).
pub fn sim(
    samples: u32,
    precision: Precision,
    stepping: Stepping,
    events: ContactEvents,
    grid: Grid,
) -> Simulation {
    Simulation {
        discard: samples / 2,
        average: samples - samples / 2,
        substeps: if grid == Grid::Impacting {
            Substeps::Auto
        } else {
            Substeps::Fixed(1)
        },
        precision,
        stepping,
        contact_events: events,
        ..Default::default()
    }
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// What a run of `bench` is told, and how it stops: `progress` hears each
/// measurement as it finishes, `warn` each warning once (a measurement's
/// repeats meet the same ones: each is said once, with the measurement it
/// belongs to), `stop()` true ends the run after the chunk in flight
/// (`stop::Interrupted`).
pub struct Hooks<'a> {
    pub progress: &'a dyn Fn(&Entry),
    pub stop: &'a (dyn Fn() -> bool + Sync),
    pub warn: &'a dyn Fn(&str),
}

/// A measurement's warnings: its repeats meet the same ones, each is kept
/// once, in the order first met.
fn gather(into: &mut Vec<String>, from: Vec<String>) {
    for w in from {
        if !into.contains(&w) {
            into.push(w);
        }
    }
}

/// Runs one configuration `repeat` times after a warm-up.
#[allow(clippy::too_many_arguments)]
fn measure(
    model: Model,
    n: usize,
    spec: &Spec,
    gpu: Option<&Gpu>,
    precision: Precision,
    events: ContactEvents,
    work: flops::Flops,
    hooks: &Hooks,
) -> Result<Entry> {
    let run_n = if gpu.is_some() {
        n
    } else {
        n.min(CPU_INSTANCES)
    };
    let l = lanes(model, run_n, spec.grid);
    let s = sim(spec.samples, precision, spec.stepping, events, spec.grid);
    // the warm-up compiles the pipeline into the driver's cache; what it
    // warns of is its own 8 samples', not the measurement's
    engine::execute_warned(
        &l[..l.len().min(64)],
        &sim(8, precision, spec.stepping, events, spec.grid),
        gpu,
        &|_, _| {},
        hooks.stop,
        &|_| {},
    )?;
    let mut walls = vec![];
    let mut steps = 0;
    let mut warnings: Vec<String> = vec![];
    for _ in 0..spec.repeat.max(1) {
        let out = engine::execute_warned(&l, &s, gpu, &|_, _| {}, hooks.stop, &|_| {})?;
        walls.push(out.info.wall_s);
        steps = out.info.instance_steps;
        gather(&mut warnings, out.info.warnings);
    }
    let min = walls.iter().copied().fold(f64::INFINITY, f64::min);
    let med = median(&mut walls);
    let rate = steps as f64 / min.max(1e-12);
    let e = Entry {
        model: model.name().to_string(),
        stepping: spec.stepping.name().into(),
        contact_events: events.name().into(),
        grid: spec.grid.name().into(),
        instances: n,
        samples: spec.samples,
        backend: if gpu.is_some() { "gpu" } else { "cpu" }.into(),
        precision: match (gpu, precision) {
            (None, _) => "f64",
            (Some(_), Precision::F32) => "f32",
            (Some(_), Precision::F64) => "f64",
        }
        .into(),
        instances_run: run_n,
        repeats: spec.repeat.max(1),
        wall_s_min: min,
        wall_s_median: med,
        instance_steps: steps,
        steps_per_s: rate,
        steps_per_s_median: steps as f64 / med.max(1e-12),
        flops_per_step_min: work.min,
        flops_per_step_max: work.max,
        gflops_min: rate * work.min as f64 / 1e9,
        gflops_max: rate * work.max as f64 / 1e9,
        vs_cpu: None,
        vs_stepped: None,
    };
    for w in warnings {
        (hooks.warn)(&format!("{}: {w}", e.label()));
    }
    Ok(e)
}

/// Every measurement of `spec`, told and stopped through `hooks`.
pub fn run(spec: &Spec, hooks: &Hooks) -> Result<Report> {
    let want_gpu = spec.backend != Backend::Cpu;
    let want_cpu = spec.backend != Backend::Gpu;
    let mut gpus: Vec<(Precision, Gpu)> = vec![];
    if want_gpu {
        for &p in &spec.precisions {
            match engine::open_backend(
                if spec.backend == Backend::Gpu {
                    Backend::Gpu
                } else {
                    Backend::Auto
                },
                spec.adapter.as_deref(),
                p,
                &spec.knobs,
            ) {
                Ok((Some(g), _)) => gpus.push((p, g)),
                Ok((None, w)) => {
                    if let Some(w) = w {
                        (hooks.warn)(&w);
                    }
                }
                // f64 where the adapter has none: measured where offered,
                // unless a run must use what it asked for (CI)
                Err(e)
                    if p == Precision::F64
                        && spec.precisions.len() > 1
                        && !spec.knobs.require_gpu =>
                {
                    (hooks.warn)(&format!("no f64 on the GPU ({e}); f32 only"))
                }
                Err(e) => return Err(e),
            }
        }
    }
    let adapter = gpus.first().map(|(_, g)| g.desc.clone());
    let mut entries = vec![];
    for &model in &spec.models {
        for &n in &spec.instances {
            let mut these: Vec<Entry> = vec![];
            for &ev in &spec.events {
                let located = ev == ContactEvents::Located;
                let work32 = flops::rk4_step::<f32>(located)?;
                let work64 = flops::rk4_step::<f64>(located)?;
                let mut gpu_entries = vec![];
                for (p, g) in &gpus {
                    let w = if *p == Precision::F32 { work32 } else { work64 };
                    let e = measure(model, n, spec, Some(g), *p, ev, w, hooks)?;
                    (hooks.progress)(&e);
                    gpu_entries.push(e);
                }
                if want_cpu {
                    let e = measure(model, n, spec, None, Precision::F64, ev, work64, hooks)?;
                    (hooks.progress)(&e);
                    let cpu_rate = e.steps_per_s;
                    for g in &mut gpu_entries {
                        g.vs_cpu = Some(g.steps_per_s / cpu_rate);
                    }
                    gpu_entries.push(e);
                }
                these.extend(gpu_entries);
            }
            // located against stepped: the same backend and precision
            let stepped: Vec<(String, String, f64)> = these
                .iter()
                .filter(|e| e.contact_events == "stepped")
                .map(|e| (e.backend.clone(), e.precision.clone(), e.wall_s_min))
                .collect();
            for e in these.iter_mut().filter(|e| e.contact_events != "stepped") {
                e.vs_stepped = stepped
                    .iter()
                    .find(|(b, p, _)| *b == e.backend && *p == e.precision)
                    .map(|(_, _, w)| e.wall_s_min / w.max(1e-12));
            }
            entries.extend(these);
        }
    }
    Ok(Report {
        tool: "gearlube-gpu",
        version: env!("CARGO_PKG_VERSION"),
        adapter,
        cpu_threads: rayon::current_num_threads(),
        cpu_instances_cap: CPU_INSTANCES,
        flops_method: FLOPS_METHOD,
        entries,
    })
}

/// The report as the table `bench` prints (Markdown, as the README's).
pub fn table(r: &Report) -> String {
    let mut t = String::new();
    t.push_str(&format!(
        "GPU: {}; CPU: {} threads (the CPU path runs at most {} instances)\n\n",
        r.adapter
            .as_ref()
            .map(|a| format!("{} ({}, {})", a.name, a.backend, a.device_type))
            .unwrap_or_else(|| "none".into()),
        r.cpu_threads,
        r.cpu_instances_cap
    ));
    t.push_str("| model | grid | scheme | N | samples | backend | precision | wall s (min / median) | instance-steps/s | GFLOP/s (min–max path) | vs CPU | vs stepped |\n");
    t.push_str("|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    for e in &r.entries {
        t.push_str(&format!(
            "| {} | {} | {} {} | {} | {} | {} | {} | {:.3} / {:.3} | {:.3e} | {:.1}–{:.1} | {} | {} |\n",
            e.model,
            e.grid,
            e.stepping,
            e.contact_events,
            e.instances,
            e.samples,
            e.backend,
            e.precision,
            e.wall_s_min,
            e.wall_s_median,
            e.steps_per_s,
            e.gflops_min,
            e.gflops_max,
            e.vs_cpu
                .map(|x| format!("{x:.2}x"))
                .unwrap_or_else(|| "".into()),
            e.vs_stepped
                .map(|x| format!("{x:.2}x"))
                .unwrap_or_else(|| "".into())
        ));
    }
    t.push_str(&format!(
        "\nwork per step: {} (f32) to {} (f64) flops at most, {} at least ({})\n",
        r.entries
            .iter()
            .find(|e| e.precision == "f32")
            .map(|e| e.flops_per_step_max)
            .unwrap_or(0),
        r.entries
            .iter()
            .find(|e| e.precision == "f64")
            .map(|e| e.flops_per_step_max)
            .unwrap_or(0),
        r.entries.first().map(|e| e.flops_per_step_min).unwrap_or(0),
        r.flops_method
    ));
    t
}

#[cfg(test)]
mod tests {
    use super::gather;

    /// Three repeats that meet the same two warnings (and one a third):
    /// each said once, in the order first met (the crossing cap's warning
    /// was printed once per repeat before; the located crossings no longer
    /// reach the cap on bench's grids, so this is where it is held).
    #[test]
    fn a_measurements_warnings_are_said_once() {
        let mut w = vec![];
        for r in 0..3 {
            let mut this = vec!["the cap".to_string(), "the substeps".to_string()];
            if r == 1 {
                this.push("a third".into());
            }
            gather(&mut w, this);
        }
        assert_eq!(w, ["the cap", "the substeps", "a third"]);
    }
}
