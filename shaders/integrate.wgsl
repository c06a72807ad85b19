// Lockstep ensemble integration: one invocation owns one instance (a lane of
// operating speeds), state and running reductions stay in the storage buffer
// between dispatches, only Metrics are read back. Twin of
// src/solver/{reduce.rs, rk4.rs, lane.rs}.

const BLOCK: u32 = 256u;
const STATUS_NOT_RUN: u32 = 0u;
const STATUS_OK: u32 = 1u;
const STATUS_DIVERGED: u32 = 2u;
const LANE_RUNNING: u32 = 0u;
const LANE_DONE: u32 = 1u;
const LANE_DIVERGED: u32 = 2u;

struct Run {
    n_discard: u32,
    n_average: u32,
    substeps: u32,
    // samples per dispatch, sized by the host to stay under the loop cap
    chunk: u32,
    n_instances: u32,
    _p0: u32,
    _p1: u32,
    _p2: u32,
}

struct Speed {
    omega_p: real,
    // RK4 substep length (s)
    h: real,
    inc_sub: u32,
    inc_rem: u32,
    inc_frac: u32,
    _pad: u32,
}

// ---- reduce.rs -------------------------------------------------------------

struct Acc {
    tot_e: real,
    tot_e2: real,
    tot_d2: real,
    blk_e: real,
    blk_e2: real,
    blk_d2: real,
    e_prev: real,
    e_ref: real,
    min_e: real,
    max_e: real,
    min_film: real,
    max_fen: real,
    max_fhn: real,
    max_torque: real,
    n_sep: u32,
    n_back: u32,
}

struct Metrics {
    rdte: real,
    odte: real,
    dte_mean: real,
    dte_std: real,
    dte_min: real,
    dte_max: real,
    separated_fraction: real,
    back_contact_fraction: real,
    min_film: real,
    max_fen: real,
    max_fhn: real,
    max_torque: real,
    status: u32,
    diverged_sample: u32,
}

fn acc_reset(acc: ptr<function, Acc>, e: real) {
    *acc = Acc(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, e, e, REAL_MAX, -REAL_MAX, REAL_MAX, 0.0, 0.0, 0.0, 0u, 0u);
}

fn acc_start_average(acc: ptr<function, Acc>, e: real) {
    (*acc).e_prev = e;
    (*acc).e_ref = e;
}

fn acc_add(acc: ptr<function, Acc>, p: Params, i: u32, e: real, f: Forces) {
    let d = e - (*acc).e_prev;
    (*acc).e_prev = e;
    let s = e - (*acc).e_ref;
    (*acc).blk_e = (*acc).blk_e + s;
    (*acc).blk_e2 = (*acc).blk_e2 + s * s;
    (*acc).blk_d2 = (*acc).blk_d2 + d * d;
    if i % BLOCK == 0u {
        (*acc).tot_e = (*acc).tot_e + (*acc).blk_e;
        (*acc).tot_e2 = (*acc).tot_e2 + (*acc).blk_e2;
        (*acc).tot_d2 = (*acc).tot_d2 + (*acc).blk_d2;
        (*acc).blk_e = 0.0;
        (*acc).blk_e2 = 0.0;
        (*acc).blk_d2 = 0.0;
    }
    (*acc).min_e = min((*acc).min_e, e);
    (*acc).max_e = max((*acc).max_e, e);
    if f.contact == CONTACT_APART {
        (*acc).n_sep = (*acc).n_sep + 1u;
    }
    if f.contact == CONTACT_BACK {
        (*acc).n_back = (*acc).n_back + 1u;
    }
    var film = max(-(e + p.delta_s), 0.0);
    if (p.flags & FLAG_FILMS_BOTH) != 0u {
        film = min(film, max(e + p.delta_s + 2.0 * p.b, 0.0));
    }
    (*acc).min_film = min((*acc).min_film, film);
    (*acc).max_fen = max((*acc).max_fen, abs(f.f_en));
    (*acc).max_fhn = max((*acc).max_fhn, abs(f.f_hn));
    (*acc).max_torque = max((*acc).max_torque, abs(f.t_mp));
}

fn acc_finish(acc: Acc, p: Params, n: u32) -> Metrics {
    let inv_n = 1.0 / real(n);
    let m = (acc.tot_e + acc.blk_e) * inv_n;
    let m2 = (acc.tot_e2 + acc.blk_e2) * inv_n;
    let var_e = max(m2 - m * m, 0.0);
    let dte_static = p.b + p.delta_s;
    let mean = dte_static + acc.e_ref + m;
    return Metrics(
        sqrt(mean * mean + var_e),
        sqrt((acc.tot_d2 + acc.blk_d2) * inv_n),
        mean,
        sqrt(var_e),
        dte_static + acc.min_e,
        dte_static + acc.max_e,
        real(acc.n_sep) * inv_n,
        real(acc.n_back) * inv_n,
        acc.min_film,
        acc.max_fen,
        acc.max_fhn,
        acc.max_torque,
        STATUS_OK,
        0u,
    );
}

fn is_sane(p: Params, e: real, v: real) -> bool {
    return abs(e) <= p.diverge_bound && abs(v) < REAL_MAX;
}

// ---- rk4.rs ----------------------------------------------------------------

// Speed::sample_carry in params.rs: the phase's fraction below one unit
fn sample_carry(sp: Speed, frac: ptr<function, u32>) -> u32 {
    let f = *frac + sp.inc_frac;
    let wrapped = f < *frac;
    *frac = f;
    return select(0u, 1u, wrapped);
}

// Speed::substep_advance in params.rs: substeps add up to the sample's advance
fn substep_advance(sp: Speed, substeps: u32, carry: ptr<function, u32>) -> u32 {
    *carry = *carry + sp.inc_rem;
    let over = *carry >= substeps;
    *carry = select(*carry, *carry - substeps, over);
    return select(sp.inc_sub, sp.inc_sub + 1u, over);
}

// Counted by the host as `substeps` loop iterations per sample. `a` is DTE''
// at the current state (the first stage); returns the forces at the new one.
fn rk4_sample(p: Params, sp: Speed, substeps: u32, psi: ptr<function, u32>, frac: ptr<function, u32>, e: ptr<function, real>, v: ptr<function, real>, a: ptr<function, real>) -> Forces {
    let h = sp.h;
    let half = 0.5 * h;
    let sixth = h / 6.0;
    var f: Forces;
    var carry = 0u;
    var extra = sample_carry(sp, frac);
    for (var n = 0u; n < substeps; n++) {
        let inc = substep_advance(sp, substeps, &carry) + extra;
        extra = 0u;
        let pm = *psi + (inc >> 1u);
        let pe = *psi + inc;
        let m_half = mesh_at(p, phase_real(pm), sp.omega_p);
        let m_end = mesh_at(p, phase_real(pe), sp.omega_p);
        let k1 = vec2<real>(*v, *a);
        let k2 = rhs_at(p, pm, m_half, *e + half * k1.x, *v + half * k1.y);
        let k3 = rhs_at(p, pm, m_half, *e + half * k2.x, *v + half * k2.y);
        let k4 = rhs_at(p, pe, m_end, *e + h * k3.x, *v + h * k3.y);
        *e = *e + sixth * (k1.x + 2.0 * k2.x + 2.0 * k3.x + k4.x);
        *v = *v + sixth * (k1.y + 2.0 * k2.y + 2.0 * k3.y + k4.y);
        *psi = pe;
        f = forces_at(p, pe, m_end, *e, *v);
        *a = f.accel;
    }
    return f;
}

// ---- lane.rs ---------------------------------------------------------------

struct State {
    e: real,
    v: real,
    acc: Acc,
    psi: u32,
    // the phase's fraction below one unit (Speed), cleared with the speed
    psi_frac: u32,
    _pad: u32,
    // samples done at the current speed
    sample: u32,
    speed_k: u32,
    lane: u32,
}

@group(0) @binding(0) var<uniform> run: Run;
@group(0) @binding(1) var<storage, read> params: array<Params>;
@group(0) @binding(2) var<storage, read> speeds: array<Speed>;
@group(0) @binding(3) var<storage, read_write> states: array<State>;
@group(0) @binding(4) var<storage, read_write> metrics: array<Metrics>;

fn instance_index(gid: vec3<u32>, nwg: vec3<u32>) -> u32 {
    return gid.x + gid.y * nwg.x * 64u;
}

// The samples of a dispatch run in segments that end where the phase changes
// (end of discard, end of an operating point), so the hot loops have no exits
// and no stores: lavapipe runs a loop with a conditional break and store about
// 3x slower. Divergence is tracked branch-free (first bad sample) and acted on
// at the segment's end; the results equal the per-sample CPU twin's.
// The model switches of this pipeline (Params.flags of every instance it
// runs). As a pipeline constant they let the driver's compiler drop the
// branches of other models: software drivers execute both sides of a branch
// under a lane mask, so without this DNF paid for the film and fourier30 terms.
// 0xFFFFFFFF: not specialised, each instance's own flags (mixed batches).
override FLAGS: u32 = 0xFFFFFFFFu;

@compute @workgroup_size(64)
fn integrate(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = instance_index(gid, nwg);
    if i >= run.n_instances {
        return;
    }
    var st = states[i];
    if st.lane != LANE_RUNNING {
        return;
    }
    var p = params[i];
    if FLAGS != 0xFFFFFFFFu {
        p.flags = FLAGS;
    }
    var sp = speeds[p.speed_first + st.speed_k];
    let total = run.n_discard + run.n_average;
    var e = st.e;
    var v = st.v;
    var psi = st.psi;
    var frac = st.psi_frac;
    var acc = st.acc;
    var left = run.chunk;
    var bad = 0u;
    loop {
        if left == 0u {
            break;
        }
        let in_discard = st.sample < run.n_discard;
        let seg = min(left, select(total, run.n_discard, in_discard) - st.sample);
        // k counts the samples actually done: should a driver cut a loop
        // short, the point stays unfinished and the host reports it
        var k = 1u;
        // the first stage of a segment's first step; later ones come from
        // the step before (rk4_sample)
        var a = forces(p, psi, sp.omega_p, e, v).accel;
        if in_discard {
            for (; k <= seg; k++) {
                rk4_sample(p, sp, run.substeps, &psi, &frac, &e, &v, &a);
                bad = select(bad, st.sample + k, bad == 0u && !is_sane(p, e, v));
            }
            acc_start_average(&acc, e);
        } else {
            for (; k <= seg; k++) {
                let f = rk4_sample(p, sp, run.substeps, &psi, &frac, &e, &v, &a);
                let j = st.sample + k;
                bad = select(bad, j, bad == 0u && !is_sane(p, e, v));
                acc_add(&acc, p, j - run.n_discard, e, f);
            }
        }
        st.sample = st.sample + (k - 1u);
        left = left - seg;
        if bad != 0u {
            metrics[p.out_first + st.speed_k] = Metrics(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, STATUS_DIVERGED, bad);
            st.lane = LANE_DIVERGED;
            break;
        }
        if st.sample == total {
            metrics[p.out_first + st.speed_k] = acc_finish(acc, p, run.n_average);
            st.speed_k = st.speed_k + 1u;
            st.sample = 0u;
            if st.speed_k == p.speed_count {
                st.lane = LANE_DONE;
                break;
            }
            sp = speeds[p.speed_first + st.speed_k];
            acc_reset(&acc, e);
            frac = 0u;
        }
    }
    st.e = e;
    st.v = v;
    st.psi = psi;
    st.psi_frac = frac;
    st.acc = acc;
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

@compute @workgroup_size(64)
fn probe(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = instance_index(gid, nwg);
    if i >= arrayLength(&probes) {
        return;
    }
    let q = probes[i];
    probe_out[i] = forces(params[q.instance], q.psi, q.omega_p, q.e, q.v);
}
