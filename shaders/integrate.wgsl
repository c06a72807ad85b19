// Lockstep ensemble integration: one invocation owns one instance (a lane of
// operating speeds), state and running reductions stay in the storage buffers
// between dispatches, only the observers' outputs are read back. Twin of
// src/solver/lane.rs with the schemes of stepping/ and the observers of
// observe/.

// invocations per workgroup, set by the host per adapter (gpu/context.rs)
override WORKGROUP: u32 = 64u;

struct Run {
    n_discard: u32,
    n_average: u32,
    substeps: u32,
    // samples per dispatch at most
    chunk: u32,
    n_instances: u32,
    // section slots per row (0: no section)
    n_points: u32,
    // the Lyapunov offset d0, f32 bits
    d0_bits: u32,
    // loop iterations a dispatch may take (lavapipe's loop cap, with room
    // to spare; 0xFFFFFFFF: none counted, the chunk keeps the dispatch
    // under the cap), and the most that one sample can take
    budget: u32,
    sample_cost: u32,
    _p0: u32,
    _p1: u32,
    _p2: u32,
}

// The model switches of this pipeline (Params.flags of every instance it
// runs). As a pipeline constant they let the driver's compiler drop the
// branches of other models: software drivers execute both sides of a branch
// under a lane mask, so without this DNF paid for the film and fourier30 terms.
// 0xFFFFFFFF: not specialised, each instance's own flags (mixed batches).
override FLAGS: u32 = 0xFFFFFFFFu;
// the section observer compiled in
override POINCARE: bool = false;
// the Lyapunov shadow compiled in
override LYAPUNOV: bool = false;

// ---- lane.rs ---------------------------------------------------------------

struct State {
    e: real,
    v: real,
    // DTE'' at (e, v) in `region` (mesh-locked; sample-locked: the region)
    a: real,
    // the Lyapunov shadow (observe/lyapunov.wgsl)
    sh_e: real,
    sh_v: real,
    sh_a: real,
    sh_sum: real,
    // mesh-locked: instance and shadow where both were last known at one
    // time (the step's start, or the shadow's), for the window's last
    // partial cycle
    mk_e: real,
    mk_v: real,
    mk_sh_e: real,
    mk_sh_v: real,
    // the legs' time into the step, and their redo targets' (Traj)
    tau: real,
    tgt_tau: real,
    sh_tau: real,
    sh_tgt_tau: real,
    acc: Acc,
    // the integration's phase and cycles (sample-locked: also the clock's)
    psi: u32,
    // the sample clock's fraction below one unit, cleared with the speed
    psi_frac: u32,
    cycles: u32,
    // mesh-locked: the sample clock at the last sample
    s_psi: u32,
    s_cycles: u32,
    // mesh-locked: the piece of a segment the integration is in; `planned`
    // bit 0: the piece is valid, bit 1: `a` and `region` are
    pc_k: u32,
    pc_u0: u32,
    pc_end: u32,
    pc_n: u32,
    pc_inc: u32,
    pc_j: u32,
    planned: u32,
    // section points seen at this operating point
    sec_count: u32,
    // samples done at the current speed
    sample: u32,
    speed_k: u32,
    lane: u32,
    // the shadow runs
    sh_on: u32,
    // the instance's and the shadow's legs through their step
    // (stepping/events.wgsl `Traj`)
    region: u32,
    q: u32,
    tgt: u32,
    next: u32,
    n: u32,
    sh_region: u32,
    sh_q: u32,
    sh_tgt: u32,
    sh_next: u32,
    sh_n: u32,
    _pad: u32,
}

@group(0) @binding(0) var<uniform> run: Run;
@group(0) @binding(1) var<storage, read> params: array<Params>;
@group(0) @binding(2) var<storage, read> speeds: array<Speed>;
@group(0) @binding(3) var<storage, read_write> states: array<State>;
@group(0) @binding(4) var<storage, read_write> metrics: array<Metrics>;
// Counters of the whole batch, at COUNTER_* (gpu/layout.rs): steps that
// reached CROSSING_CAP and were finished stepped, legs of no time (rare:
// the manifest reports the totals), lanes finished, the fewest samples done
// by a lane still running as 0xFFFFFFFF minus them (cleared by the host
// before each dispatch; 0: none running), lane loops the driver cut short,
// lanes still running that took no sample in a dispatch.
@group(0) @binding(13) var<storage, read_write> counters: array<atomic<u32>>;

fn instance_index(gid: vec3<u32>, nwg: vec3<u32>) -> u32 {
    return gid.x + gid.y * nwg.x * WORKGROUP;
}

fn diverged_row() -> Metrics {
    return Metrics(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, STATUS_DIVERGED, 0u);
}

// What the stepping schemes carry of a lane beside its trajectories (the
// instance `base` and its shadow `sh`, Traj) and the sample clock, which
// the lane loop holds as variables of their own (a pointer argument must be
// to a whole variable: WGSL without unrestricted pointer parameters, and
// naga's SPIR-V writer fails on one to a member): the state and contact at
// the last sample; `a_valid`: `base.a` and `base.region` hold; whether the
// shadow runs; the first sample that went bad (0: none). Mesh-locked also:
// the integration's phase and cycles, the piece of a segment it is in and
// the state where instance and shadow were last known at one time (for the
// window's last partial cycle).
struct Track {
    es: real,
    vs: real,
    contact: u32,
    a_valid: bool,
    sh_on: bool,
    bad: u32,
    u: u32,
    cyc: u32,
    pc: Piece,
    planned: bool,
    mk: vec4<real>,
}

fn track_load(st: ptr<function, State>) -> Track {
    var t: Track;
    t.a_valid = ((*st).planned & 2u) != 0u;
    t.sh_on = (*st).sh_on != 0u;
    t.u = (*st).psi;
    t.cyc = (*st).cycles;
    t.pc = Piece((*st).pc_k, (*st).pc_u0, (*st).pc_end, (*st).pc_n, (*st).pc_inc, (*st).pc_j);
    t.planned = ((*st).planned & 1u) != 0u;
    t.mk = vec4<real>((*st).mk_e, (*st).mk_v, (*st).mk_sh_e, (*st).mk_sh_v);
    return t;
}

// The operating point's observers finish into its row; (e, v): where the
// instance is, beside the shadow at (she, shv).
fn finish_point(p: Params, row: u32, acc: Acc, ord: OrderSet, pl: Plugins, sec: u32, sum: real, she: real, shv: real, e: real, v: real) {
    if LYAPUNOV {
        lyap_sums[row] = shadow_finish(sum, she, shv, e, v, inv_omega_n(p));
    }
    metrics[row] = acc_finish(acc, p, run.n_average);
    if ORDER_COUNT > 0u {
        orders_finish(ord, row, (acc.tot_e + acc.blk_e) / real(run.n_average), run.n_average);
    }
    if POINCARE {
        poincare_finish(row, sec);
    }
    if PLUGINS != 0u {
        plugins_finish(pl, row, run.n_average);
    }
}

// The sample the scheme took (the Track's last, at `clock`): sample i of
// the point, in the averaging window or not. Divergence is tracked
// branch-free (the first bad sample) and acted on at the segment's end.
fn lane_sample(p: Params, t: ptr<function, Track>, clock: Clock, acc: ptr<function, Acc>, ord: ptr<function, OrderSet>, pl: ptr<function, Plugins>, i: u32, averaged: bool) {
    let es = (*t).es;
    let vs = (*t).vs;
    (*t).bad = select((*t).bad, i, (*t).bad == 0u && !is_sane(p, es, vs));
    if averaged {
        let j = i - run.n_discard;
        acc_add_sample(acc, p, j, es, (*t).contact);
        if ORDER_COUNT > 0u {
            orders_add(ord, j, es - (*acc).e_ref, clock.cycles, clock.psi);
        }
        if PLUGINS != 0u {
            plugins_add(pl, Seen(j, es, vs, clock.psi, clock.cycles, (*t).contact));
        }
    }
}

// The lane loop (twin of solver/lane.rs `run_lane_stoppable`), one for both
// steppings: the module's stepping gives its segment start and leg step
// (`segment_start`, `leg_step`: stepping/sample_locked.wgsl `sl_`,
// stepping/mesh_locked.wgsl `ml_`). The samples of a dispatch run in segments that end
// where the phase changes (end of discard, end of an operating point), so
// the hot loop has no exits and no stores: lavapipe runs a loop with a
// conditional break and store about 3x slower. One iteration of the hot
// loop is one leg of the instance and one of its shadow: a whole step
// where nothing crosses, a trial or a redo where something does. The legs
// of a sample interval vary from lane to lane (a cut adds a step, a
// crossing two legs), and a loop over samples with a loop of legs inside
// would make every lane of a SIMD group wait for the one with most legs.
// The same legs in the same order as the CPU twin.
fn lane_run(inst: u32, st: ptr<function, State>, p: Params) {
    var sp = speeds[p.speed_first + (*st).speed_k];
    let total = run.n_discard + run.n_average;
    var base = Traj((*st).e, (*st).v, (*st).a, (*st).tau, (*st).tgt_tau, (*st).region, (*st).q, (*st).tgt, (*st).next, (*st).n);
    var sh = Traj((*st).sh_e, (*st).sh_v, (*st).sh_a, (*st).sh_tau, (*st).sh_tgt_tau, (*st).sh_region, (*st).sh_q, (*st).sh_tgt, (*st).sh_next, (*st).sh_n);
    // sample-locked, the integration's clock is the sample clock
    var clock = Clock(select((*st).psi, (*st).s_psi, MESH_LOCKED), (*st).psi_frac, select((*st).cycles, (*st).s_cycles, MESH_LOCKED));
    // the next sample's clock (mesh-locked), the substep (sample-locked)
    var next = clock;
    var sub: Substep;
    var acc = (*st).acc;
    var ord = orders_load(inst);
    var pl = plugins_load(inst);
    var sec = (*st).sec_count;
    var sum = (*st).sh_sum;
    var capped = vec2<u32>(0u);
    var t = track_load(st);
    let inv_wn = inv_omega_n(p);
    var left = run.chunk;
    // Loop iterations the invocation's SIMD group has taken in this
    // dispatch, as lavapipe counts them against its cap: a group runs a loop
    // until its last lane leaves it, so each inner loop adds the most any
    // lane of the group took (group_max over the lanes in it; every lane
    // still in the loop has seen each of its iterations, so inside it a
    // lane's own count is the group's). The dispatch ends at the sample after
    // which one more (`sample_cost` at most) could overrun the budget. The
    // chunk the host asks for fits the cap at every sample's worst case
    // with the refinement unrolled; the count is what covers the refinement
    // as a loop (events.wgsl `newton_loop`: the counted budget), whose worst
    // case is many times its usual once a leg. Without subgroup operations
    // (the chunked budget) `run.budget` is 0xFFFFFFFF and nothing ends early.
    var used = 0u;
    var did = 0u;
    loop {
        if left == 0u || used + run.sample_cost + LANE_LOOP_COST > run.budget {
            break;
        }
        used = used + LANE_LOOP_COST;
        let in_discard = (*st).sample < run.n_discard;
        let seg = min(left, select(total, run.n_discard, in_discard) - (*st).sample);
        let row = p.out_first + (*st).speed_k;
        segment_start(p, sp, &t, &base, &sh, &clock, &next, &sub, &sum, in_discard);
        // k counts the samples actually done, j the loop's iterations; the
        // segment ends at `until`, earlier where the budget runs out. Should
        // a driver cut the loop short (k below `until`) the host is told.
        var k = 0u;
        var j = 0u;
        var until = seg;
        loop {
            j = j + 1u;
            if k == until {
                break;
            }
            let i = (*st).sample + k + 1u;
            refine_passes = 0u;
            let stepped = leg_step(p, &sp, &t, &base, &sh, &clock, &next, &sub, &acc, &sec, &sum, &capped, i, total, row, inv_wn);
            if REFINE_LOOP && EVENTS == 1u {
                // each leg the iteration took (the instance's, and the
                // shadow's where compiled in) ran its refinement loop at
                // least once, as often as the group's slowest lane needed
                j = j + select(1u, 2u, LYAPUNOV) * max(1u, group_max(refine_passes));
            }
            if stepped {
                lane_sample(p, &t, clock, &acc, &ord, &pl, i, !in_discard);
                k = k + 1u;
                until = select(until, k, used + j + run.sample_cost + 1u > run.budget);
            }
        }
        used = used + group_max(j);
        if k != until {
            atomicAdd(&counters[COUNTER_DRIVER_CUTS], 1u);
        }
        (*st).sample = (*st).sample + k;
        left = left - k;
        did = did + k;
        if in_discard {
            acc_start_average(&acc, t.es);
        }
        if t.bad != 0u {
            var m = diverged_row();
            m.diverged_sample = t.bad;
            metrics[row] = m;
            (*st).lane = LANE_DIVERGED;
            atomicAdd(&counters[COUNTER_LANES_FINISHED], 1u);
            break;
        }
        if (*st).sample == total {
            let at = select(vec4<real>(base.e, base.v, sh.e, sh.v), t.mk, MESH_LOCKED);
            finish_point(p, row, acc, ord, pl, sec, sum, at.z, at.w, at.x, at.y);
            t.sh_on = false;
            // the next speed starts at this sample
            base = Traj(t.es, t.vs, 0.0, 0.0, 0.0, 0u, 0u, 0u, 0u, 0u);
            t.u = clock.psi;
            t.cyc = clock.cycles;
            t.planned = false;
            t.a_valid = false;
            (*st).speed_k = (*st).speed_k + 1u;
            (*st).sample = 0u;
            if (*st).speed_k == p.speed_count {
                (*st).lane = LANE_DONE;
                atomicAdd(&counters[COUNTER_LANES_FINISHED], 1u);
                break;
            }
            sp = speeds[p.speed_first + (*st).speed_k];
            acc_reset(&acc, base.e);
            ord = orders_clear();
            sec = 0u;
            clock.frac = 0u;
        }
    }
    store_trajectories(st, base, sh);
    (*st).psi = select(clock.psi, t.u, MESH_LOCKED);
    (*st).cycles = select(clock.cycles, t.cyc, MESH_LOCKED);
    (*st).s_psi = clock.psi;
    (*st).psi_frac = clock.frac;
    (*st).s_cycles = clock.cycles;
    (*st).acc = acc;
    (*st).sec_count = sec;
    track_store(st, t);
    (*st).sh_sum = sum;
    (*st).sh_on = select(0u, 1u, t.sh_on);
    if ORDER_COUNT > 0u {
        orders_store(inst, ord);
    }
    if PLUGINS != 0u {
        plugins_store(inst, pl);
    }
    if capped.x > 0u {
        atomicAdd(&counters[COUNTER_CAPPED_STEPS], capped.x);
    }
    if capped.y > 0u {
        atomicAdd(&counters[COUNTER_ZERO_TIME_LEGS], capped.y);
    }
    if (*st).lane == LANE_RUNNING {
        let points = (*st).speed_k;
        let done = select(0xFFFFFFFEu, points * total + (*st).sample, points < 0xFFFFFFFEu / total);
        atomicMax(&counters[COUNTER_FEWEST_SAMPLES], 0xFFFFFFFFu - done);
        if did == 0u {
            atomicAdd(&counters[COUNTER_STALLED], 1u);
        }
    }
}

fn track_store(st: ptr<function, State>, t: Track) {
    (*st).mk_e = t.mk.x;
    (*st).mk_v = t.mk.y;
    (*st).mk_sh_e = t.mk.z;
    (*st).mk_sh_v = t.mk.w;
    (*st).pc_k = t.pc.k;
    (*st).pc_u0 = t.pc.u0;
    (*st).pc_end = t.pc.end;
    (*st).pc_n = t.pc.n;
    (*st).pc_inc = t.pc.inc;
    (*st).pc_j = t.pc.j;
    (*st).planned = select(0u, 1u, t.planned) | select(0u, 2u, t.a_valid);
}

// the instance's trajectory and its shadow's, field by field
fn store_trajectories(st: ptr<function, State>, base: Traj, sh: Traj) {
    (*st).e = base.e;
    (*st).sh_e = sh.e;
    (*st).v = base.v;
    (*st).sh_v = sh.v;
    (*st).a = base.a;
    (*st).sh_a = sh.a;
    (*st).region = base.region;
    (*st).sh_region = sh.region;
    (*st).q = base.q;
    (*st).sh_q = sh.q;
    (*st).tau = base.tau;
    (*st).sh_tau = sh.tau;
    (*st).tgt_tau = base.tgt_tau;
    (*st).sh_tgt_tau = sh.tgt_tau;
    (*st).tgt = base.tgt;
    (*st).sh_tgt = sh.tgt;
    (*st).next = base.next;
    (*st).sh_next = sh.next;
    (*st).n = base.n;
    (*st).sh_n = sh.n;
}

// The entry point. The stepping is the module's (MESH_LOCKED and the
// scheme that `segment_start` and `leg_step` forward to: src/gpu/shader.rs
// `stepping_glue`), so a pipeline compiles only its own scheme.
@compute @workgroup_size(WORKGROUP)
fn integrate(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = instance_index(gid, nwg);
    if i >= run.n_instances || states[i].lane != LANE_RUNNING {
        return;
    }
    var p = params[i];
    if FLAGS != 0xFFFFFFFFu {
        p.flags = FLAGS;
    }
    var st = states[i];
    lane_run(i, &st, p);
    states[i] = st;
}

// ---- term-by-term probe: forces at given states -----------------------------

struct Probe {
    e: real,
    v: real,
    omega_p: real,
    psi: u32,
    instance: u32,
}

@group(0) @binding(5) var<storage, read> probes: array<Probe>;
@group(0) @binding(6) var<storage, read_write> probe_out: array<Forces>;

@compute @workgroup_size(WORKGROUP)
fn probe(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = instance_index(gid, nwg);
    if i < arrayLength(&probes) {
        let q = probes[i];
        probe_out[i] = forces(params[q.instance], q.psi, q.omega_p, q.e, q.v);
    }
}

// ---- the crossing search fed given steps (stepping/events.wgsl) -------------

struct CrossingProbe {
    e0: real,
    v0: real,
    e1: real,
    v1: real,
    h: real,
    region: u32,
    instance: u32,
}

@group(0) @binding(14) var<storage, read> crossing_probes: array<CrossingProbe>;
@group(0) @binding(15) var<storage, read_write> crossing_out: array<vec2<real>>;

// (θ*, the region entered) of each step's first crossing, as a leg finds it
@compute @workgroup_size(WORKGROUP)
fn crossing_probe(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = instance_index(gid, nwg);
    if i >= arrayLength(&crossing_probes) {
        return;
    }
    let q = crossing_probes[i];
    crossing_out[i] = crossing(params[q.instance], q.region, q.e0, q.v0, q.e1, q.v1, q.h);
}

// ---- the orders observer fed given samples ----------------------------------

// s = e - e_ref, the sample's phase and cycles
struct OrderSample {
    s: real,
    psi: u32,
    cycles: u32,
}

@group(0) @binding(11) var<storage, read> order_samples: array<OrderSample>;

// one invocation: every sample into the orders, amplitudes into row 0
@compute @workgroup_size(1)
fn orders_probe() {
    var ord = orders_clear();
    let n = arrayLength(&order_samples);
    var sum = real(0.0);
    for (var i = 0u; i < n; i++) {
        let x = order_samples[i];
        orders_add(&ord, i + 1u, x.s, x.cycles, x.psi);
        sum = sum + x.s;
    }
    orders_finish(ord, 0u, sum / real(n), n);
}
