//! The GPU path: lanes laid out for the kernel, batched to the device's
//! binding limits, dispatched, and their observer outputs read back as
//! points.

use super::*;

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
    plugins: u32,
) -> Vec<Point<f64>> {
    let off = crate::observe::plugins::offsets();
    let all = crate::observe::plugins::all::<f64>();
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
                // the enabled plug-ins' columns from their fixed places
                extra: all
                    .iter()
                    .enumerate()
                    .filter(|(i, _)| plugins & 1 << i != 0)
                    .flat_map(|(i, p)| {
                        let first = row * off.columns + off.each[i].1;
                        out.extra[first..first + p.columns().len()].iter()
                    })
                    .map(|x| x.f64())
                    .collect(),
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
    tally: &mut Tally,
    ends: bool,
) -> Result<Vec<TaskOut>> {
    let mut out: Vec<TaskOut> = vec![TaskOut::default(); lanes.len()];
    let per = sim.samples_per_point();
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
    let plugins = crate::observe::plugins::mask(&sim.diag.observers);
    let off = crate::observe::plugins::offsets();
    let max_bind = gpu.limits.max_storage_buffer_binding_size as usize;
    let rsz = std::mem::size_of::<R>();
    // bytes per lane and per row of the largest buffer of each kind
    let lane_sizes = [
        std::mem::size_of::<gpu::layout::GpuState<R>>(),
        std::mem::size_of::<crate::observe::orders::OrderAcc<R>>()
            * crate::observe::orders::MAX_ORDERS
            * (!orders.is_empty()) as usize,
        rsz * off.state * (plugins != 0) as usize,
    ];
    let row_sizes = [
        std::mem::size_of::<Metrics<R>>(),
        2 * rsz * (points + 1),
        rsz * orders.len(),
        rsz,
        rsz * off.columns * (plugins != 0) as usize,
    ];
    let spp = sim.samples_per_point() as u32;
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
        if chunk > cap && !gpu.unsafe_chunk {
            bail!(
                "chunk_samples = {chunk} exceeds {cap}, the most that stays under the software driver's loop cap with {n} substeps ({})",
                sim.stepping.name()
            );
        }
        tally.chunks.push(chunk);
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
            let starts: Vec<Start<R>> = batch.iter().map(|l| l.init.map(R::c)).collect();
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
                ends,
                stepping: sim.stepping,
                events: sim.contact_events,
                points: points as u32,
                orders: &orders,
                lyapunov: sim.diag.lyapunov.then(|| {
                    crate::observe::lyapunov::offset_bits(
                        sim.diag
                            .offset(!R::WIDE, sim.contact_events == ContactEvents::Located),
                    )
                }),
                plugins,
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
            tally.legs += res.legs;
            for (j, &i) in idx[start..end].iter().enumerate() {
                let p = &params[j];
                out[i] = TaskOut {
                    points: points_of(
                        &res,
                        p.out_first as usize,
                        p.speed_count as usize,
                        points,
                        orders.len(),
                        plugins,
                    ),
                    end: res
                        .ends
                        .get(j)
                        .copied()
                        .flatten()
                        .map(|s| s.map(|x| x.f64())),
                };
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
/// GPU path in the configured precision; `ends`: read each lane's end
/// state back too.
#[allow(clippy::too_many_arguments)]
pub fn run_gpu(
    gpu: &Gpu,
    kernels: &Kernels,
    lanes: &[Lane],
    substeps: &[u32],
    sim: &Simulation,
    progress: Progress,
    stop: &(dyn Fn() -> bool + Sync),
    tally: &mut Tally,
    ends: bool,
) -> Result<Vec<TaskOut>> {
    match kernels {
        Kernels::F32(k) => {
            run_gpu_typed::<f32>(gpu, k, lanes, substeps, sim, progress, stop, tally, ends)
        }
        Kernels::F64(k) => {
            run_gpu_typed::<f64>(gpu, k, lanes, substeps, sim, progress, stop, tally, ends)
        }
    }
}
