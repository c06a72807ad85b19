//! Buffers, chunked dispatch and readback: the host side of the kernel, kept
//! as small as wgpu's own compute examples.

use super::context::Gpu;
use super::layout::*;
use super::shader::{
    LoopShape, counted_iterations_per_sample, loop_iterations_per_sample, max_chunk, source,
};
use crate::model::{Forces, Params, Real, Speed};
use crate::observe::moments::{Acc, Metrics, acc_reset};
use crate::observe::orders::{MAX_ORDERS, OrderAcc};
use crate::solver::Start;
use crate::stepping::{ContactEvents, Stepping};
use anyhow::{Result, anyhow, bail};
use std::collections::HashMap;
use std::marker::PhantomData;
use std::sync::Mutex;
use std::time::Instant;
use wgpu::util::DeviceExt;

/// What specialises an `integrate` pipeline (its override constants).
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct Variant {
    /// model flags of every instance, or u32::MAX for a mixed batch
    pub flags: u32,
    pub stepping: Stepping,
    pub events: ContactEvents,
    pub poincare: bool,
    /// m = 4k of each order
    pub orders: Vec<u32>,
    pub lyapunov: bool,
    /// the plug-in observers' bits (`observe::plugins::mask`)
    pub plugins: u32,
}

/// Compiled pipelines for one precision: `integrate` once per variant,
/// the probes general.
pub struct Kernel<R> {
    /// sample-locked, mesh-locked (`shader::stepping_glue`); the probes
    /// from the second
    modules: [wgpu::ShaderModule; 2],
    layout: wgpu::BindGroupLayout,
    pipeline_layout: wgpu::PipelineLayout,
    integrate: Mutex<HashMap<Variant, wgpu::ComputePipeline>>,
    probe: wgpu::ComputePipeline,
    orders_probe: Mutex<HashMap<Vec<u32>, wgpu::ComputePipeline>>,
    /// how its dispatches stay under the loop cap (`Budget::of` the GPU it
    /// was built for): the refinements are loops only where it is counted
    pub budget: Budget,
    _r: PhantomData<R>,
}

fn storage_entry(binding: u32, read_only: bool) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only },
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

/// The bindings of `integrate`: run, params, speeds, states, metrics, then
/// the observers' (sections, section counts, order sums, amplitudes, the
/// Lyapunov sums, the plug-ins' lane states and rows). All
/// are bound whatever is compiled in (a disabled observer gets a one-element
/// buffer), so the layout is fixed.
const INTEGRATE_BINDINGS: [(u32, bool); 13] = [
    (1, true),
    (2, true),
    (3, false),
    (4, false),
    (7, false),
    (8, false),
    (9, false),
    (10, false),
    (12, false),
    (13, false),
    (14, false),
    (15, false),
    (0, true),
];

fn order_constants(orders: &[u32]) -> Vec<(String, f64)> {
    let mut c = vec![("ORDER_COUNT".to_string(), orders.len() as f64)];
    for (j, m) in orders.iter().enumerate() {
        c.push((format!("ORDER_M{j}"), *m as f64));
    }
    c
}

impl<R: Real> Kernel<R> {
    pub fn new(gpu: &Gpu) -> Result<Self> {
        let scope = gpu.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let budget = Budget::of(gpu);
        let module = |stepping: Stepping| {
            gpu.device
                .create_shader_module(wgpu::ShaderModuleDescriptor {
                    label: Some(stepping.name()),
                    source: wgpu::ShaderSource::Wgsl(
                        source::<R>(stepping, budget == Budget::Counted).into(),
                    ),
                })
        };
        let modules = [module(Stepping::SampleLocked), module(Stepping::MeshLocked)];
        let entries: Vec<wgpu::BindGroupLayoutEntry> = INTEGRATE_BINDINGS
            .iter()
            .map(|&(b, ro)| {
                if b == 0 {
                    wgpu::BindGroupLayoutEntry {
                        binding: 0,
                        visibility: wgpu::ShaderStages::COMPUTE,
                        ty: wgpu::BindingType::Buffer {
                            ty: wgpu::BufferBindingType::Uniform,
                            has_dynamic_offset: false,
                            min_binding_size: None,
                        },
                        count: None,
                    }
                } else {
                    storage_entry(b, ro)
                }
            })
            .collect();
        let layout = gpu
            .device
            .create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some("integrate"),
                entries: &entries,
            });
        let pipeline_layout = gpu
            .device
            .create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("integrate"),
                bind_group_layouts: &[Some(&layout)],
                immediate_size: 0,
            });
        let probe = pipeline(
            gpu,
            &modules[1],
            None,
            "probe",
            &[("WORKGROUP", gpu.workgroup as f64)],
        );
        if let Some(e) = pollster::block_on(scope.pop()) {
            bail!(
                "the {} kernel failed to compile on {}: {e}",
                R::WGSL,
                gpu.desc.name
            );
        }
        Ok(Kernel {
            modules,
            budget,
            layout,
            pipeline_layout,
            integrate: Mutex::default(),
            probe,
            orders_probe: Mutex::default(),
            _r: PhantomData,
        })
    }

    fn integrate(&self, gpu: &Gpu, v: &Variant) -> Result<wgpu::ComputePipeline> {
        let mut cache = self.integrate.lock().expect("pipeline cache");
        if let Some(p) = cache.get(v) {
            return Ok(p.clone());
        }
        let mut constants: Vec<(String, f64)> = vec![
            ("FLAGS".into(), v.flags as f64),
            (
                "EVENTS".into(),
                match v.events {
                    ContactEvents::Stepped => 0.0,
                    ContactEvents::Located => 1.0,
                },
            ),
            ("POINCARE".into(), v.poincare as u32 as f64),
            ("LYAPUNOV".into(), v.lyapunov as u32 as f64),
            ("PLUGINS".into(), v.plugins as f64),
            ("WORKGROUP".into(), gpu.workgroup as f64),
        ];
        constants.extend(order_constants(&v.orders));
        let c: Vec<(&str, f64)> = constants.iter().map(|(k, x)| (k.as_str(), *x)).collect();
        let scope = gpu.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let module = match v.stepping {
            Stepping::SampleLocked => &self.modules[0],
            Stepping::MeshLocked => &self.modules[1],
        };
        let p = pipeline(gpu, module, Some(&self.pipeline_layout), "integrate", &c);
        if let Some(e) = pollster::block_on(scope.pop()) {
            bail!(
                "the {} kernel failed to compile on {} ({v:?}): {e}",
                R::WGSL,
                gpu.desc.name
            );
        }
        cache.insert(v.clone(), p.clone());
        Ok(p)
    }
}

fn pipeline(
    gpu: &Gpu,
    module: &wgpu::ShaderModule,
    layout: Option<&wgpu::PipelineLayout>,
    entry: &str,
    constants: &[(&str, f64)],
) -> wgpu::ComputePipeline {
    gpu.device
        .create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(entry),
            layout,
            module,
            entry_point: Some(entry),
            compilation_options: wgpu::PipelineCompilationOptions {
                constants,
                ..Default::default()
            },
            cache: None,
        })
}

/// Lanes sharing substeps, stepping, diagnostics and averaging window, run
/// together.
pub struct Batch<'a, R> {
    /// per lane; speed_first/speed_count/out_first set
    pub params: &'a [Params<R>],
    /// (with the mesh-locked schedule for `MeshLocked`)
    pub speeds: &'a [Speed<R>],
    /// sum of speed_count over lanes
    pub rows: usize,
    pub discard: u32,
    pub average: u32,
    pub substeps: u32,
    /// samples per dispatch at most (<= max_chunk of `shape` unless the
    /// budget is counted: `Budget::of`)
    pub chunk: u32,
    pub shape: LoopShape,
    /// starting state per lane
    pub start: &'a [Start<R>],
    /// read each lane's end state back (`BatchOut::ends`)
    pub ends: bool,
    pub stepping: Stepping,
    pub events: ContactEvents,
    /// section points kept per row (0: none)
    pub points: u32,
    /// m = 4k of each order
    pub orders: &'a [u32],
    /// the Lyapunov shadow, its offset d0 as f32 bits
    pub lyapunov: Option<u32>,
    /// the plug-in observers switched on (`observe::plugins::mask`)
    pub plugins: u32,
}

/// What a batch reports per row: the moments, the section ring (`points`
/// slots a row, then a scratch slot) with the count of points seen, the
/// order amplitudes, the shadow's Σ ln(|δ|/d0) (empty without it), the
/// plug-ins' columns (`plugins::offsets().columns` a row; empty without
/// them).
pub struct BatchOut<R> {
    pub metrics: Vec<Metrics<R>>,
    pub sections: Vec<[R; 2]>,
    pub section_counts: Vec<u32>,
    pub amps: Vec<R>,
    pub lyap: Vec<R>,
    pub extra: Vec<R>,
    /// steps that reached the crossing cap and legs of no time, over the
    /// batch
    pub legs: crate::stepping::events::LegCounts,
    /// per lane, where it ended (None: it diverged), when the batch asked
    pub ends: Vec<Option<Start<R>>>,
    /// dispatches the batch took
    pub dispatches: u64,
}

fn storage<T: bytemuck::Pod>(gpu: &Gpu, label: &str, data: &[T], write: bool) -> wgpu::Buffer {
    let mut usage = wgpu::BufferUsages::STORAGE;
    if write {
        usage |= wgpu::BufferUsages::COPY_SRC;
    }
    gpu.device
        .create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(label),
            contents: bytemuck::cast_slice(data),
            usage,
        })
}

/// A zeroed read-write buffer of n elements (at least one).
fn zeroed<T: bytemuck::Pod>(gpu: &Gpu, label: &str, n: usize) -> wgpu::Buffer {
    gpu.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: (n.max(1) * std::mem::size_of::<T>()) as u64,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    })
}

fn read_back<T: bytemuck::Pod>(gpu: &Gpu, src: &wgpu::Buffer, n: usize) -> Result<Vec<T>> {
    if n == 0 {
        return Ok(vec![]);
    }
    let size = (n * std::mem::size_of::<T>()) as u64;
    let staging = gpu.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("staging"),
        size,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let mut enc = gpu.device.create_command_encoder(&Default::default());
    enc.copy_buffer_to_buffer(src, 0, &staging, 0, size);
    gpu.queue.submit([enc.finish()]);
    let (tx, rx) = std::sync::mpsc::channel();
    staging.map_async(wgpu::MapMode::Read, .., move |r| {
        let _ = tx.send(r);
    });
    gpu.device
        .poll(wgpu::PollType::wait_indefinitely())
        .map_err(|e| anyhow!("GPU failed while reading results back: {e}"))?;
    rx.recv()?
        .map_err(|e| anyhow!("could not map the result buffer: {e}"))?;
    let view = staging
        .get_mapped_range(..)
        .map_err(|e| anyhow!("could not read the result buffer: {e}"))?;
    let out = bytemuck::cast_slice::<u8, T>(&view).to_vec();
    drop(view);
    staging.unmap();
    Ok(out)
}

/// How a dispatch stays under the software driver's loop cap.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Budget {
    /// The kernel counts its SIMD group's loop iterations (subgroup
    /// operations: `shader::group_glue`) and ends a dispatch at the sample
    /// after which one more could pass the budget; the host dispatches
    /// until every lane is done. The count is what lets a located leg's
    /// refinement be a loop (events.wgsl `exit_refine`), which the chunk's
    /// worst case does not bound; any chunk is then safe, and the engine
    /// still asks for `max_chunk` samples a dispatch, so dispatches stay
    /// as short as the chunked budget's (progress, Ctrl-C).
    Counted,
    /// The chunk alone keeps the dispatch under the cap, at the worst case
    /// of every sample (`max_chunk`), with the refinement unrolled: an
    /// adapter without subgroup operations (wgpu's GL backend),
    /// GEARLUBE_CHUNKED=1, or GEARLUBE_UNSAFE_CHUNK (which lets a chunk
    /// past it, to find the cap).
    Chunked,
}

impl Budget {
    pub fn of(gpu: &Gpu) -> Budget {
        if gpu.subgroups && !gpu.unsafe_chunk {
            Budget::Counted
        } else {
            Budget::Chunked
        }
    }

    /// `Run.budget`: the loop iterations a dispatch may take, or none
    /// counted.
    fn iterations(self, gpu: &Gpu) -> u32 {
        match self {
            Budget::Counted => gpu.loop_budget,
            Budget::Chunked => u32::MAX,
        }
    }
}

/// Workgroups for n invocations: 2-D when one dimension is not enough.
fn workgroups(gpu: &Gpu, n: usize) -> (u32, u32) {
    let wg = n.div_ceil(gpu.workgroup as usize) as u64;
    let max = gpu.limits.max_compute_workgroups_per_dimension as u64;
    if wg <= max {
        (wg as u32, 1)
    } else {
        (max as u32, wg.div_ceil(max) as u32)
    }
}

fn entry(binding: u32, buf: &wgpu::Buffer) -> wgpu::BindGroupEntry<'_> {
    wgpu::BindGroupEntry {
        binding,
        resource: buf.as_entire_binding(),
    }
}

/// Integrates every lane of the batch on the GPU and returns its rows.
/// `progress(samples)` is told how many samples per lane are done after each
/// submission; `stop()` true ends the run early with an error.
pub fn run_batch<R: Real>(
    gpu: &Gpu,
    kernel: &Kernel<R>,
    b: &Batch<R>,
    progress: &mut dyn FnMut(u64),
    stop: &dyn Fn() -> bool,
) -> Result<BatchOut<R>> {
    let n = b.params.len();
    if b.orders.len() > MAX_ORDERS {
        bail!("{} orders; at most {MAX_ORDERS}", b.orders.len());
    }
    // one model combination: a pipeline specialised to it; mixed: the
    // general one (FLAGS = u32::MAX reads each instance's flags)
    let first = b.params.first().map(|p| p.flags).unwrap_or(0);
    let flags = if b.params.iter().all(|p| p.flags == first) {
        first
    } else {
        u32::MAX
    };
    let integrate = kernel.integrate(
        gpu,
        &Variant {
            flags,
            stepping: b.stepping,
            events: b.events,
            poincare: b.points > 0,
            orders: b.orders.to_vec(),
            lyapunov: b.lyapunov.is_some(),
            plugins: b.plugins,
        },
    )?;
    let budget = kernel.budget;
    let cap = max_chunk(b.shape, b.discard + b.average);
    if b.chunk == 0 || (b.chunk > cap && budget == Budget::Chunked && !gpu.unsafe_chunk) {
        bail!(
            "chunk of {} samples per dispatch is outside 1..={cap} for {:?} (loop cap)",
            b.chunk,
            b.shape
        );
    }
    let states: Vec<GpuState<R>> = b
        .start
        .iter()
        .map(|s| {
            let mut acc = Acc::default();
            acc_reset(&mut acc, s.e);
            GpuState {
                e: s.e,
                v: s.v,
                acc,
                psi: s.psi,
                s_psi: s.psi,
                psi_frac: s.frac,
                cycles: s.cycles,
                s_cycles: s.cycles,
                lane: LANE_RUNNING,
                ..GpuState::default()
            }
        })
        .collect();
    let run = RunUniform {
        n_discard: b.discard,
        n_average: b.average,
        substeps: b.substeps,
        chunk: b.chunk,
        n_instances: n as u32,
        n_points: b.points,
        d0_bits: b.lyapunov.unwrap_or(0),
        budget: budget.iterations(gpu),
        sample_cost: match budget {
            Budget::Counted => counted_iterations_per_sample(b.shape, R::WIDE),
            Budget::Chunked => loop_iterations_per_sample(b.shape),
        }
        .min(u32::MAX as u64) as u32,
        ..RunUniform::default()
    };
    let oom = gpu.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
    let uniform = gpu
        .device
        .create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("run"),
            contents: bytemuck::bytes_of(&run),
            usage: wgpu::BufferUsages::UNIFORM,
        });
    let params = storage(gpu, "params", b.params, false);
    let speeds = storage(gpu, "speeds", b.speeds, false);
    let state_buf = storage(gpu, "states", &states, true);
    let metrics = storage(
        gpu,
        "metrics",
        &vec![Metrics::<R>::default(); b.rows.max(1)],
        true,
    );
    let np = b.points as usize;
    let no = b.orders.len();
    // a scratch slot per row after its ring (poincare.wgsl)
    let sections = zeroed::<[R; 2]>(gpu, "sections", if np > 0 { b.rows * (np + 1) } else { 0 });
    let counts = zeroed::<u32>(gpu, "section counts", if np > 0 { b.rows } else { 0 });
    let order_acc =
        zeroed::<OrderAcc<R>>(gpu, "order sums", if no > 0 { n * MAX_ORDERS } else { 0 });
    let amps = zeroed::<R>(gpu, "amplitudes", b.rows * no);
    let nl = if b.lyapunov.is_some() { b.rows } else { 0 };
    let lyap = zeroed::<R>(gpu, "lyapunov sums", nl);
    let off = crate::observe::plugins::offsets();
    let (pl_lanes, pl_rows) = if b.plugins != 0 {
        (n * off.state, b.rows * off.columns)
    } else {
        (0, 0)
    };
    let plugin_lanes = zeroed::<R>(gpu, "plug-in states", pl_lanes);
    let plugin_rows = zeroed::<R>(gpu, "plug-in rows", pl_rows);
    let counters = gpu
        .device
        .create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("counters"),
            contents: bytemuck::cast_slice(&[0u32; COUNTERS]),
            usage: wgpu::BufferUsages::STORAGE
                | wgpu::BufferUsages::COPY_SRC
                | wgpu::BufferUsages::COPY_DST,
        });
    if let Some(e) = pollster::block_on(oom.pop()) {
        bail!("out of GPU memory for {n} instances: {e}");
    }
    let bind = gpu.device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("integrate"),
        layout: &kernel.layout,
        entries: &[
            entry(0, &uniform),
            entry(1, &params),
            entry(2, &speeds),
            entry(3, &state_buf),
            entry(4, &metrics),
            entry(7, &sections),
            entry(8, &counts),
            entry(9, &order_acc),
            entry(10, &amps),
            entry(12, &lyap),
            entry(13, &counters),
            entry(14, &plugin_lanes),
            entry(15, &plugin_rows),
        ],
    });
    if b.params.iter().any(|p| p.speed_count == 0) {
        bail!("a lane of the batch has no operating speed");
    }
    let max_speeds = b.params.iter().map(|p| p.speed_count).max().unwrap_or(0) as u64;
    let samples = max_speeds * (b.discard as u64 + b.average as u64);
    let (wx, wy) = workgroups(gpu, n);
    // Dispatches until every lane is done. Several per submission, grown
    // until one takes ~0.1 s and no more than the slowest lane's samples
    // left seem to need, so the progress bar moves and Ctrl-C is seen
    // without per-dispatch overhead; a lane already done returns at once.
    let mut per_submit = 1u64;
    let mut dispatches = 0u64;
    let mut fewest = 0u64;
    let mut finished = 0u32;
    // the fewest samples a dispatch has taken (the chunk, counted: at
    // least one sample of every running lane)
    let mut per_dispatch = u64::MAX;
    while finished < n as u32 && n > 0 && samples > 0 {
        if stop() {
            return Err(crate::stop::Interrupted.into());
        }
        let left = samples.saturating_sub(fewest);
        let k = if per_dispatch == u64::MAX {
            1
        } else {
            per_submit.min(left.div_ceil(per_dispatch.max(1)).max(1))
        };
        let t0 = Instant::now();
        let mut enc = gpu.device.create_command_encoder(&Default::default());
        for _ in 0..k {
            // the fewest samples are the last dispatch's
            enc.clear_buffer(
                &counters,
                (COUNTER_FEWEST_SAMPLES as usize * 4) as u64,
                Some(4),
            );
            let mut pass = enc.begin_compute_pass(&Default::default());
            pass.set_pipeline(&integrate);
            pass.set_bind_group(0, &bind, &[]);
            pass.dispatch_workgroups(wx, wy, 1);
        }
        gpu.queue.submit([enc.finish()]);
        gpu.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| anyhow!("GPU failed during the run (device lost or timed out): {e}"))?;
        dispatches += k;
        let c = read_back::<u32>(gpu, &counters, COUNTERS)?;
        if c[COUNTER_DRIVER_CUTS as usize] > 0 {
            // the lanes it cut come back unfinished (STATUS_NOT_RUN), which
            // the engine reports; going on would integrate on from a
            // sample's middle
            break;
        }
        if c[COUNTER_STALLED as usize] > 0 {
            bail!(
                "{} lanes took no sample in a dispatch ({budget:?} budget, {} loop iterations a sample at most)",
                c[COUNTER_STALLED as usize],
                run.sample_cost
            );
        }
        let was = fewest;
        finished = c[COUNTER_LANES_FINISHED as usize];
        // stored as u32::MAX - samples, by atomicMax; 0: no lane running
        fewest = match c[COUNTER_FEWEST_SAMPLES as usize] {
            0 => samples,
            m => ((u32::MAX - m) as u64).min(samples),
        };
        per_dispatch = per_dispatch.min(fewest.saturating_sub(was).max(1).div_ceil(k));
        progress(fewest);
        let dt = t0.elapsed().as_secs_f64();
        if dt < 0.1 && per_submit < 4096 {
            per_submit *= 2;
        }
    }
    Ok(BatchOut {
        metrics: read_back::<Metrics<R>>(gpu, &metrics, b.rows)?,
        sections: read_back::<[R; 2]>(gpu, &sections, if np > 0 { b.rows * (np + 1) } else { 0 })?,
        section_counts: read_back::<u32>(gpu, &counts, if np > 0 { b.rows } else { 0 })?,
        amps: read_back::<R>(gpu, &amps, b.rows * no)?,
        lyap: read_back::<R>(gpu, &lyap, nl)?,
        extra: read_back::<R>(gpu, &plugin_rows, pl_rows)?,
        legs: {
            let c = read_back::<u32>(gpu, &counters, COUNTERS)?;
            crate::stepping::events::LegCounts {
                capped_steps: c[COUNTER_CAPPED_STEPS as usize] as u64,
                zero_time_legs: c[COUNTER_ZERO_TIME_LEGS as usize] as u64,
            }
        },
        ends: if b.ends {
            read_back::<GpuState<R>>(gpu, &state_buf, n)?
                .iter()
                .map(|st| st.end(b.stepping))
                .collect()
        } else {
            vec![]
        },
        dispatches,
    })
}

/// Forces at given states (the term-by-term check of the kernel's physics).
pub fn probe<R: Real>(
    gpu: &Gpu,
    kernel: &Kernel<R>,
    params: &[Params<R>],
    probes: &[Probe<R>],
) -> Result<Vec<Forces<R>>> {
    let pbuf = storage(gpu, "params", params, false);
    let qbuf = storage(gpu, "probes", probes, false);
    let out = storage(
        gpu,
        "probe_out",
        &vec![Forces::<R>::default(); probes.len()],
        true,
    );
    let layout = kernel.probe.get_bind_group_layout(0);
    let bind = gpu.device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("probe"),
        layout: &layout,
        entries: &[entry(1, &pbuf), entry(5, &qbuf), entry(6, &out)],
    });
    let (wx, wy) = workgroups(gpu, probes.len());
    let mut enc = gpu.device.create_command_encoder(&Default::default());
    {
        let mut pass = enc.begin_compute_pass(&Default::default());
        pass.set_pipeline(&kernel.probe);
        pass.set_bind_group(0, &bind, &[]);
        pass.dispatch_workgroups(wx, wy, 1);
    }
    gpu.queue.submit([enc.finish()]);
    read_back(gpu, &out, probes.len())
}

/// The crossing search of the located contact events on given steps: for
/// each, (θ*, the region entered) of the first crossing out of its region
/// on its Hermite, as `stepping::events::crossing` finds it on the CPU (θ*
/// above 1: none). The test of the kernel's crossing search on known cubics.
pub fn crossing_probe<R: Real>(
    gpu: &Gpu,
    kernel: &Kernel<R>,
    params: &[Params<R>],
    steps: &[CrossingProbe<R>],
) -> Result<Vec<[R; 2]>> {
    let pl = pipeline(
        gpu,
        &kernel.modules[1],
        None,
        "crossing_probe",
        &[("WORKGROUP", gpu.workgroup as f64)],
    );
    let pbuf = storage(gpu, "params", params, false);
    let qbuf = storage(gpu, "crossing probes", steps, false);
    let out = storage(
        gpu,
        "crossing_out",
        &vec![[R::zero(); 2]; steps.len()],
        true,
    );
    let layout = pl.get_bind_group_layout(0);
    let bind = gpu.device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("crossing_probe"),
        layout: &layout,
        entries: &[entry(1, &pbuf), entry(14, &qbuf), entry(15, &out)],
    });
    let (wx, wy) = workgroups(gpu, steps.len());
    let mut enc = gpu.device.create_command_encoder(&Default::default());
    {
        let mut pass = enc.begin_compute_pass(&Default::default());
        pass.set_pipeline(&pl);
        pass.set_bind_group(0, &bind, &[]);
        pass.dispatch_workgroups(wx, wy, 1);
    }
    gpu.queue.submit([enc.finish()]);
    read_back(gpu, &out, steps.len())
}

/// The orders observer on given samples (one invocation, every sample in
/// order): the amplitudes of `orders` (m = 4k), as `orders_finish` makes
/// them. The test of the kernel's accumulators on a known signal.
pub fn orders_probe<R: Real>(
    gpu: &Gpu,
    kernel: &Kernel<R>,
    orders: &[u32],
    samples: &[OrderSample<R>],
) -> Result<Vec<R>> {
    let pl = {
        let mut cache = kernel.orders_probe.lock().expect("pipeline cache");
        cache
            .entry(orders.to_vec())
            .or_insert_with(|| {
                let c = order_constants(orders);
                let c: Vec<(&str, f64)> = c.iter().map(|(k, x)| (k.as_str(), *x)).collect();
                pipeline(gpu, &kernel.modules[1], None, "orders_probe", &c)
            })
            .clone()
    };
    let inp = storage(gpu, "order samples", samples, false);
    let amps = zeroed::<R>(gpu, "amplitudes", orders.len());
    let layout = pl.get_bind_group_layout(0);
    let bind = gpu.device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("orders_probe"),
        layout: &layout,
        entries: &[entry(10, &amps), entry(11, &inp)],
    });
    let mut enc = gpu.device.create_command_encoder(&Default::default());
    {
        let mut pass = enc.begin_compute_pass(&Default::default());
        pass.set_pipeline(&pl);
        pass.set_bind_group(0, &bind, &[]);
        pass.dispatch_workgroups(1, 1, 1);
    }
    gpu.queue.submit([enc.finish()]);
    read_back(gpu, &amps, orders.len())
}
