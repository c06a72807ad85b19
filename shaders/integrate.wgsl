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
    // samples per dispatch, sized by the host to stay under the loop cap
    chunk: u32,
    n_instances: u32,
    // section slots per row (0: no section)
    n_points: u32,
    // the Lyapunov offset d0, f32 bits
    d0_bits: u32,
    _p: u32,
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
// [steps that reached CROSSING_CAP and were finished stepped, legs of no
// time] (counters for the whole batch: rare, and the manifest reports the
// totals)
@group(0) @binding(13) var<storage, read_write> capped_steps: array<atomic<u32>>;

fn instance_index(gid: vec3<u32>, nwg: vec3<u32>) -> u32 {
    return gid.x + gid.y * nwg.x * WORKGROUP;
}

fn diverged_row() -> Metrics {
    return Metrics(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, STATUS_DIVERGED, 0u);
}

// The operating point's observers finish into its row; (e, v): where the
// instance is, beside the shadow.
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

// The samples of a dispatch run in segments that end where the phase changes
// (end of discard, end of an operating point), so the hot loops have no exits
// and no stores: lavapipe runs a loop with a conditional break and store about
// 3x slower. Divergence is tracked branch-free (first bad sample) and acted on
// at the segment's end; the results equal the per-sample CPU twin's.
fn sample_locked_run(inst: u32, st: ptr<function, State>, p: Params) {
    var sp = speeds[p.speed_first + (*st).speed_k];
    let total = run.n_discard + run.n_average;
    var base = Traj((*st).e, (*st).v, 0.0, 0.0, 0.0, (*st).region, 0u, 0u, 0u, 0u);
    var known = ((*st).planned & 2u) != 0u;
    var clock = Clock((*st).psi, (*st).psi_frac, (*st).cycles);
    var acc = (*st).acc;
    var ord = orders_load(inst);
    var pl = plugins_load(inst);
    var sec = (*st).sec_count;
    var sh = Traj((*st).sh_e, (*st).sh_v, (*st).sh_a, 0.0, 0.0, (*st).sh_region, 0u, 0u, 0u, 0u);
    var sum = (*st).sh_sum;
    var sh_on = (*st).sh_on != 0u;
    var capped = vec2<u32>(0u);
    let inv_wn = inv_omega_n(p);
    var left = run.chunk;
    var bad = 0u;
    loop {
        if left == 0u {
            break;
        }
        let in_discard = (*st).sample < run.n_discard;
        let seg = min(left, select(total, run.n_discard, in_discard) - (*st).sample);
        let row = p.out_first + (*st).speed_k;
        // k counts the samples actually done: should a driver cut a loop
        // short, the point stays unfinished and the host reports it
        var k = 1u;
        // the first stage of a segment's first step (in the region the
        // trajectory is in); later ones come from the step before
        if !known {
            base.region = region_of(p, base.e);
            known = true;
        }
        let fr0 = Frame(clock.psi, 0u, 0.0, sp.omega_p, false, 0u, 0u, 0u);
        base.a = forces_region(p, fr0, 0u, clock.psi, mesh_at(p, phase_real(clock.psi), sp.omega_p), base.region, base.e, base.v).accel;
        if in_discard {
            for (; k <= seg; k++) {
                rk4_sample(p, sp, run.substeps, &clock, &base, false, row, &sec, &sh, false, &capped);
                bad = select(bad, (*st).sample + k, bad == 0u && !is_sane(p, base.e, base.v));
            }
            acc_start_average(&acc, base.e);
        } else {
            if LYAPUNOV && !sh_on {
                // the averaging window starts here
                sh = shadow_start(base.e, base.v);
                sum = 0.0;
                sh.region = region_of(p, sh.e);
                sh.a = forces(p, clock.psi, sp.omega_p, sh.e, sh.v).accel;
                sh_on = true;
            }
            for (; k <= seg; k++) {
                let c0 = clock.cycles;
                let f = rk4_sample(p, sp, run.substeps, &clock, &base, true, row, &sec, &sh, true, &capped);
                if LYAPUNOV && clock.cycles != c0 {
                    shadow_renormalize(&sh, &sum, base.e, base.v, inv_wn);
                    sh.region = region_of(p, sh.e);
                    sh.a = forces(p, clock.psi, sp.omega_p, sh.e, sh.v).accel;
                }
                let j = (*st).sample + k;
                bad = select(bad, j, bad == 0u && !is_sane(p, base.e, base.v));
                acc_add(&acc, p, j - run.n_discard, base.e, f);
                if ORDER_COUNT > 0u {
                    orders_add(&ord, j - run.n_discard, base.e - acc.e_ref, clock.cycles, clock.psi);
                }
                if PLUGINS != 0u {
                    plugins_add(&pl, Seen(j - run.n_discard, base.e, base.v, clock.psi, clock.cycles, f.contact));
                }
            }
        }
        (*st).sample = (*st).sample + (k - 1u);
        left = left - seg;
        if bad != 0u {
            var m = diverged_row();
            m.diverged_sample = bad;
            metrics[row] = m;
            (*st).lane = LANE_DIVERGED;
            break;
        }
        if (*st).sample == total {
            finish_point(p, row, acc, ord, pl, sec, sum, sh.e, sh.v, base.e, base.v);
            sh_on = false;
            known = false;
            (*st).speed_k = (*st).speed_k + 1u;
            (*st).sample = 0u;
            if (*st).speed_k == p.speed_count {
                (*st).lane = LANE_DONE;
                break;
            }
            sp = speeds[p.speed_first + (*st).speed_k];
            acc_reset(&acc, base.e);
            ord = orders_clear();
            sec = 0u;
            clock.frac = 0u;
        }
    }
    (*st).e = base.e;
    (*st).v = base.v;
    (*st).region = base.region;
    (*st).planned = select(0u, 2u, known);
    (*st).psi = clock.psi;
    (*st).psi_frac = clock.frac;
    (*st).cycles = clock.cycles;
    (*st).acc = acc;
    (*st).sec_count = sec;
    store_shadow(st, sh, sum, sh_on);
    if ORDER_COUNT > 0u {
        orders_store(inst, ord);
    }
    if PLUGINS != 0u {
        plugins_store(inst, pl);
    }
    if capped.x > 0u {
        atomicAdd(&capped_steps[0], capped.x);
    }
    if capped.y > 0u {
        atomicAdd(&capped_steps[1], capped.y);
    }
}

fn store_shadow(st: ptr<function, State>, sh: Traj, sum: real, on: bool) {
    (*st).sh_e = sh.e;
    (*st).sh_v = sh.v;
    (*st).sh_a = sh.a;
    (*st).sh_sum = sum;
    (*st).sh_region = sh.region;
    (*st).sh_q = sh.q;
    (*st).sh_tau = sh.tau;
    (*st).sh_tgt_tau = sh.tgt_tau;
    (*st).sh_tgt = sh.tgt;
    (*st).sh_next = sh.next;
    (*st).sh_n = sh.n;
    (*st).sh_on = select(0u, 1u, on);
}

// Segmented like the sample-locked loop (discard, average, the point's
// end), so finishing a point and changing speed stay out of the hot loop.
// Inside a segment one iteration is one leg (stepping/events.wgsl) of the
// instance and one of its shadow: a whole step where nothing crosses, a
// trial or a redo where something does. The legs of a sample interval vary
// from lane to lane (a cut adds a step, a crossing two legs), and a
// lockstep loop over samples would pay each lane's extra legs for all of
// them. The leg that holds a sample reads it off its Hermite interpolant
// (cheap: the force peaks are taken at the leg ends, so a sample needs no
// force evaluation). The same legs in the same order as the CPU twin.
fn mesh_locked_run(inst: u32, st: ptr<function, State>, p: Params) {
    var sp = speeds[p.speed_first + (*st).speed_k];
    let total = run.n_discard + run.n_average;
    let located = EVENTS == 1u;
    var base = Traj((*st).e, (*st).v, (*st).a, (*st).tau, (*st).tgt_tau, (*st).region, (*st).q, (*st).tgt, (*st).next, (*st).n);
    var sh = Traj((*st).sh_e, (*st).sh_v, (*st).sh_a, (*st).sh_tau, (*st).sh_tgt_tau, (*st).sh_region, (*st).sh_q, (*st).sh_tgt, (*st).sh_next, (*st).sh_n);
    var sum = (*st).sh_sum;
    var mk = vec4<real>((*st).mk_e, (*st).mk_v, (*st).mk_sh_e, (*st).mk_sh_v);
    var u = (*st).psi;
    var cyc = (*st).cycles;
    var clock = Clock((*st).s_psi, (*st).psi_frac, (*st).s_cycles);
    var pc = Piece((*st).pc_k, (*st).pc_u0, (*st).pc_end, (*st).pc_n, (*st).pc_inc, (*st).pc_j);
    var planned = ((*st).planned & 1u) != 0u;
    var a_valid = ((*st).planned & 2u) != 0u;
    var acc = (*st).acc;
    var ord = orders_load(inst);
    var pl = plugins_load(inst);
    var sec = (*st).sec_count;
    var sh_on = (*st).sh_on != 0u;
    var capped = vec2<u32>(0u);
    let inv_wn = inv_omega_n(p);
    var left = run.chunk;
    var bad = 0u;
    loop {
        if left == 0u {
            break;
        }
        let in_discard = (*st).sample < run.n_discard;
        let seg = min(left, select(total, run.n_discard, in_discard) - (*st).sample);
        let row = p.out_first + (*st).speed_k;
        if !a_valid {
            base.region = region_of(p, base.e);
            base.a = forces_locked(p, sp.seg_regime[segment_of(sp, u)], u, sp.omega_p, base.e, base.v).accel;
            a_valid = true;
            mk = vec4<real>(base.e, base.v, sh.e, sh.v);
        }
        if LYAPUNOV && !in_discard && !sh_on {
            // the averaging window starts here, at the integration's state
            // (ahead of its first sample by less than a step, inside a step
            // a crossing split)
            let b = select(u, piece_step(pc).x, planned);
            sh = shadow_start(base.e, base.v);
            sum = 0.0;
            sh.region = region_of(p, sh.e);
            sh.q = base.q;
            sh.tau = base.tau;
            sh.a = forces_locked(p, sp.seg_regime[segment_of(sp, b)], b + base.q, sp.omega_p, sh.e, sh.v).accel;
            sh_on = true;
            mk = vec4<real>(base.e, base.v, sh.e, sh.v);
        }
        // the last sample's state (where the next speed starts)
        var es = base.e;
        var vs = base.v;
        // samples done in this segment, and the next one's clock
        var k = 0u;
        var s = clock;
        clock_advance(sp, &s);
        loop {
            if k == seg {
                break;
            }
            let i = (*st).sample + k + 1u;
            if !planned {
                pc = plan_piece(sp, run.substeps, u);
                planned = true;
            }
            let flags = sp.seg_regime[pc.k];
            let ba = piece_step(pc);
            let end_flags = select(flags, sp.seg_regime[(pc.k + 1u) % sp.n_seg], pc.j + 1u == pc.n);
            let fr = Frame(ba.x, ba.y, real(ba.y) * sp.h_unit, sp.omega_p, true, flags, end_flags, sp.inc_whole / FILM_LEGS_PER_SAMPLE);
            // the sample is ahead of the step's start by less than a cycle
            let rel = s.psi - ba.x;
            var keep = false;
            if base.q != ba.y {
                let lo = leg(p, fr, &base, located);
                count_leg(&capped, lo);
                let holds = lo.accepted && leg_holds(lo.q0, lo.q1, rel, s.frac);
                keep = holds && i == total;
                if holds {
                    let th = leg_theta(fr, lo, rel, s.frac);
                    let x = hermite(lo.e0, lo.v0, base.e, base.v, lo.h, th);
                    es = x.x;
                    vs = x.y;
                    bad = select(bad, i, bad == 0u && !is_sane(p, es, vs));
                    if !in_discard {
                        acc_add_sample(&acc, p, i - run.n_discard, es, contact_state(p, es));
                        if ORDER_COUNT > 0u {
                            orders_add(&ord, i - run.n_discard, es - acc.e_ref, s.cycles, s.psi);
                        }
                        if PLUGINS != 0u {
                            plugins_add(&pl, Seen(i - run.n_discard, es, vs, s.psi, s.cycles, contact_state(p, es)));
                        }
                    }
                    clock = s;
                    clock_advance(sp, &s);
                    k = k + 1u;
                }
                // a leg's end belongs to the interval of the next sample
                // after it: averaged or not
                let averaged = select(i > run.n_discard, i >= run.n_discard && i < total, holds);
                if lo.accepted && !keep && averaged {
                    acc_add_peaks(&acc, abs(lo.f.f_en), abs(lo.f.f_hn), abs(lo.f.t_mp));
                }
                if POINCARE {
                    let cycle_start = lo.accepted && !keep && lo.q1 == ba.y && pc.j + 1u == pc.n && pc.end == 0u;
                    poincare_add(row, &sec, base.e, base.v, cycle_start && averaged);
                }
            }
            if LYAPUNOV && sh_on && !keep && sh.q != ba.y {
                // the shadow takes the instance's step, its own legs
                let lo = leg(p, fr, &sh, located);
                count_leg(&capped, lo);
            }
            if !keep && base.q == ba.y && (!(LYAPUNOV && sh_on) || sh.q == ba.y) {
                pc.j = pc.j + 1u;
                begin_step(&base);
                begin_step(&sh);
                if pc.j == pc.n {
                    u = pc.end;
                    planned = false;
                    cyc = cyc + select(0u, 1u, pc.end == 0u);
                    if LYAPUNOV && sh_on && pc.end == 0u {
                        shadow_renormalize(&sh, &sum, base.e, base.v, inv_wn);
                        sh.region = region_of(p, sh.e);
                        sh.a = forces_locked(p, end_flags, 0u, sp.omega_p, sh.e, sh.v).accel;
                    }
                }
                mk = vec4<real>(base.e, base.v, sh.e, sh.v);
            }
        }
        (*st).sample = (*st).sample + k;
        left = left - seg;
        if in_discard {
            acc_start_average(&acc, es);
        }
        if bad != 0u {
            var m = diverged_row();
            m.diverged_sample = bad;
            metrics[row] = m;
            (*st).lane = LANE_DIVERGED;
            break;
        }
        if (*st).sample == total {
            // the window's last partial cycle from where instance and
            // shadow were last known together
            finish_point(p, row, acc, ord, pl, sec, sum, mk.z, mk.w, mk.x, mk.y);
            sh_on = false;
            // the next speed starts at this sample
            base = Traj(es, vs, 0.0, 0.0, 0.0, 0u, 0u, 0u, 0u, 0u);
            u = clock.psi;
            cyc = clock.cycles;
            planned = false;
            a_valid = false;
            (*st).speed_k = (*st).speed_k + 1u;
            (*st).sample = 0u;
            if (*st).speed_k == p.speed_count {
                (*st).lane = LANE_DONE;
                break;
            }
            sp = speeds[p.speed_first + (*st).speed_k];
            acc_reset(&acc, base.e);
            ord = orders_clear();
            sec = 0u;
            clock.frac = 0u;
        }
    }
    (*st).e = base.e;
    (*st).v = base.v;
    (*st).a = base.a;
    (*st).region = base.region;
    (*st).q = base.q;
    (*st).tau = base.tau;
    (*st).tgt_tau = base.tgt_tau;
    (*st).tgt = base.tgt;
    (*st).next = base.next;
    (*st).n = base.n;
    (*st).mk_e = mk.x;
    (*st).mk_v = mk.y;
    (*st).mk_sh_e = mk.z;
    (*st).mk_sh_v = mk.w;
    (*st).psi = u;
    (*st).cycles = cyc;
    (*st).s_psi = clock.psi;
    (*st).psi_frac = clock.frac;
    (*st).s_cycles = clock.cycles;
    (*st).pc_k = pc.k;
    (*st).pc_u0 = pc.u0;
    (*st).pc_end = pc.end;
    (*st).pc_n = pc.n;
    (*st).pc_inc = pc.inc;
    (*st).pc_j = pc.j;
    (*st).planned = select(0u, 1u, planned) | select(0u, 2u, a_valid);
    (*st).acc = acc;
    (*st).sec_count = sec;
    store_shadow(st, sh, sum, sh_on);
    if ORDER_COUNT > 0u {
        orders_store(inst, ord);
    }
    if PLUGINS != 0u {
        plugins_store(inst, pl);
    }
    if capped.x > 0u {
        atomicAdd(&capped_steps[0], capped.x);
    }
    if capped.y > 0u {
        atomicAdd(&capped_steps[1], capped.y);
    }
}

// One entry point per stepping (src/stepping), so that a pipeline compiles
// only its own loop: software drivers inline every call of an entry point
// before they fold the constants that make the other one dead.
fn lane_start(gid: vec3<u32>, nwg: vec3<u32>) -> u32 {
    let i = instance_index(gid, nwg);
    if i >= run.n_instances || states[i].lane != LANE_RUNNING {
        return 0xFFFFFFFFu;
    }
    return i;
}

fn lane_params(i: u32) -> Params {
    var p = params[i];
    if FLAGS != 0xFFFFFFFFu {
        p.flags = FLAGS;
    }
    return p;
}

@compute @workgroup_size(WORKGROUP)
fn integrate_sample_locked(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = lane_start(gid, nwg);
    if i == 0xFFFFFFFFu {
        return;
    }
    var st = states[i];
    sample_locked_run(i, &st, lane_params(i));
    states[i] = st;
}

@compute @workgroup_size(WORKGROUP)
fn integrate_mesh_locked(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = lane_start(gid, nwg);
    if i == 0xFFFFFFFFu {
        return;
    }
    var st = states[i];
    mesh_locked_run(i, &st, lane_params(i));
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
    if i >= arrayLength(&probes) {
        return;
    }
    let q = probes[i];
    probe_out[i] = forces(params[q.instance], q.psi, q.omega_p, q.e, q.v);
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
