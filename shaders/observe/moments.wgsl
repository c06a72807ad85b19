// Moments and extremes of an operating point: twin of src/observe/moments.rs.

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
    acc_add_sample(acc, p, i, e, f.contact);
    acc_add_peaks(acc, abs(f.f_en), abs(f.f_hn), abs(f.t_mp));
}

fn acc_add_peaks(acc: ptr<function, Acc>, f_en: real, f_hn: real, t_mp: real) {
    (*acc).max_fen = max((*acc).max_fen, f_en);
    (*acc).max_fhn = max((*acc).max_fhn, f_hn);
    (*acc).max_torque = max((*acc).max_torque, t_mp);
}

fn acc_add_sample(acc: ptr<function, Acc>, p: Params, i: u32, e: real, contact: u32) {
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
    if contact == CONTACT_APART {
        (*acc).n_sep = (*acc).n_sep + 1u;
    }
    if contact == CONTACT_BACK {
        (*acc).n_back = (*acc).n_back + 1u;
    }
    var film = max(-(e + p.delta_s), 0.0);
    if (p.flags & FLAG_FILMS_BOTH) != 0u {
        film = min(film, max(e + p.delta_s + 2.0 * p.b, 0.0));
    }
    (*acc).min_film = min((*acc).min_film, film);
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
