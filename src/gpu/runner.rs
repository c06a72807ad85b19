//! Buffers, chunked dispatch and readback: the host side of the kernel, kept
//! as small as wgpu's own compute examples.

use super::context::Gpu;
use super::layout::{GpuState, LANE_RUNNING, Probe, RunUniform};
use super::shader::{max_chunk, source};
use crate::model::{Forces, Params, Real, Speed};
use crate::solver::reduce::{Acc, Metrics, acc_reset};
use anyhow::{Result, anyhow, bail};
use std::collections::HashMap;
use std::marker::PhantomData;
use std::sync::Mutex;
use std::time::Instant;
use wgpu::util::DeviceExt;

/// Compiled pipelines for one precision: `integrate` once per model-flags
/// value (a pipeline constant, `FLAGS` in the shader), `probe` general.
pub struct Kernel<R> {
    module: wgpu::ShaderModule,
    integrate: Mutex<HashMap<u32, wgpu::ComputePipeline>>,
    probe: wgpu::ComputePipeline,
    _r: PhantomData<R>,
}

fn pipeline(
    gpu: &Gpu,
    module: &wgpu::ShaderModule,
    entry: &str,
    constants: &[(&str, f64)],
) -> wgpu::ComputePipeline {
    gpu.device
        .create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(entry),
            layout: None,
            module,
            entry_point: Some(entry),
            compilation_options: wgpu::PipelineCompilationOptions {
                constants,
                ..Default::default()
            },
            cache: None,
        })
}

impl<R: Real> Kernel<R> {
    pub fn new(gpu: &Gpu) -> Result<Self> {
        let scope = gpu.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let module = gpu
            .device
            .create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some("gearlube kernel"),
                source: wgpu::ShaderSource::Wgsl(source::<R>().into()),
            });
        let probe = pipeline(gpu, &module, "probe", &[]);
        if let Some(e) = pollster::block_on(scope.pop()) {
            bail!(
                "the {} kernel failed to compile on {}: {e}",
                R::WGSL,
                gpu.desc.name
            );
        }
        Ok(Kernel {
            module,
            integrate: Mutex::default(),
            probe,
            _r: PhantomData,
        })
    }

    fn integrate(&self, gpu: &Gpu, flags: u32) -> Result<wgpu::ComputePipeline> {
        let mut cache = self.integrate.lock().expect("pipeline cache");
        if let Some(p) = cache.get(&flags) {
            return Ok(p.clone());
        }
        let scope = gpu.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let p = pipeline(gpu, &self.module, "integrate", &[("FLAGS", flags as f64)]);
        if let Some(e) = pollster::block_on(scope.pop()) {
            bail!(
                "the {} kernel failed to compile on {} (flags {flags}): {e}",
                R::WGSL,
                gpu.desc.name
            );
        }
        cache.insert(flags, p.clone());
        Ok(p)
    }
}

/// Lanes sharing substeps and averaging window, run together.
pub struct Batch<'a, R> {
    /// per lane; speed_first/speed_count/out_first set
    pub params: &'a [Params<R>],
    pub speeds: &'a [Speed<R>],
    /// sum of speed_count over lanes
    pub rows: usize,
    pub discard: u32,
    pub average: u32,
    pub substeps: u32,
    /// samples per dispatch (<= max_chunk)
    pub chunk: u32,
    /// starting state per lane
    pub start: &'a [(R, R, u32)],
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

fn read_back<T: bytemuck::Pod>(gpu: &Gpu, src: &wgpu::Buffer, n: usize) -> Result<Vec<T>> {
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

/// Workgroups for n invocations of 64: 2-D when one dimension is not enough.
fn workgroups(gpu: &Gpu, n: usize) -> (u32, u32) {
    let wg = n.div_ceil(64) as u64;
    let max = gpu.limits.max_compute_workgroups_per_dimension as u64;
    if wg <= max {
        (wg as u32, 1)
    } else {
        (max as u32, wg.div_ceil(max) as u32)
    }
}

/// Integrates every lane of the batch on the GPU and returns the metrics rows.
/// `progress(samples)` is told how many samples per lane are done after each
/// submission; `stop()` true ends the run early with an error.
pub fn run_batch<R: Real>(
    gpu: &Gpu,
    kernel: &Kernel<R>,
    b: &Batch<R>,
    progress: &mut dyn FnMut(u64),
    stop: &dyn Fn() -> bool,
) -> Result<Vec<Metrics<R>>> {
    let n = b.params.len();
    // one model combination: a pipeline specialised to it; mixed: the
    // general one (FLAGS = u32::MAX reads each instance's flags)
    let first = b.params.first().map(|p| p.flags).unwrap_or(0);
    let flags = if b.params.iter().all(|p| p.flags == first) {
        first
    } else {
        u32::MAX
    };
    let integrate = kernel.integrate(gpu, flags)?;
    let fourier = b
        .params
        .iter()
        .any(|p| p.flags & crate::model::physics::FLAG_FOURIER != 0);
    let cap = max_chunk(b.substeps, fourier, b.discard + b.average);
    if b.chunk == 0 || (b.chunk > cap && !super::shader::chunk_cap_bypassed()) {
        bail!(
            "chunk of {} samples per dispatch is outside 1..={cap} for {} substeps (loop cap)",
            b.chunk,
            b.substeps
        );
    }
    let states: Vec<GpuState<R>> = b
        .start
        .iter()
        .map(|&(e, v, psi)| {
            let mut acc = Acc::default();
            acc_reset(&mut acc, e);
            GpuState {
                e,
                v,
                acc,
                psi,
                psi_frac: 0,
                _pad: 0,
                sample: 0,
                speed_k: 0,
                lane: LANE_RUNNING,
            }
        })
        .collect();
    let run = RunUniform {
        n_discard: b.discard,
        n_average: b.average,
        substeps: b.substeps,
        chunk: b.chunk,
        n_instances: n as u32,
        _p: [0; 3],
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
    if let Some(e) = pollster::block_on(oom.pop()) {
        bail!("out of GPU memory for {n} instances: {e}");
    }
    let layout = integrate.get_bind_group_layout(0);
    let bind = gpu.device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("integrate"),
        layout: &layout,
        entries: &[
            wgpu::BindGroupEntry {
                binding: 0,
                resource: uniform.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 1,
                resource: params.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 2,
                resource: speeds.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 3,
                resource: state_buf.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 4,
                resource: metrics.as_entire_binding(),
            },
        ],
    });
    let max_speeds = b.params.iter().map(|p| p.speed_count).max().unwrap_or(0) as u64;
    let samples = max_speeds * (b.discard as u64 + b.average as u64);
    let dispatches = samples.div_ceil(b.chunk as u64);
    let (wx, wy) = workgroups(gpu, n);
    // several dispatches per submission, grown until one takes ~0.2 s, so the
    // progress bar moves and Ctrl-C is seen without per-dispatch overhead
    let mut per_submit = 1u64;
    let mut done = 0u64;
    while done < dispatches {
        if stop() {
            bail!("interrupted");
        }
        let k = per_submit.min(dispatches - done);
        let t0 = Instant::now();
        let mut enc = gpu.device.create_command_encoder(&Default::default());
        {
            let mut pass = enc.begin_compute_pass(&Default::default());
            pass.set_pipeline(&integrate);
            pass.set_bind_group(0, &bind, &[]);
            for _ in 0..k {
                pass.dispatch_workgroups(wx, wy, 1);
            }
        }
        gpu.queue.submit([enc.finish()]);
        gpu.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| anyhow!("GPU failed during the run (device lost or timed out): {e}"))?;
        done += k;
        progress((done * b.chunk as u64).min(samples));
        let dt = t0.elapsed().as_secs_f64();
        if dt < 0.1 && per_submit < 4096 {
            per_submit *= 2;
        }
    }
    let out = read_back::<Metrics<R>>(gpu, &metrics, b.rows)?;
    Ok(out)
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
        entries: &[
            wgpu::BindGroupEntry {
                binding: 1,
                resource: pbuf.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 5,
                resource: qbuf.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 6,
                resource: out.as_entire_binding(),
            },
        ],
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
