#!/usr/bin/env python3
"""The seeded faults of tests/FAULTS.md as (name, file, text, faulty text):
regenerates tests/faults/*.patch against the tree it is run in (each fault
applied alone, `git diff` taken, the file restored). Run it after the code
a fault touches has moved or changed; a fault whose text is gone stops it
with the file named, so the entry can be updated by hand."""
import subprocess, sys, os
os.chdir(os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', '..'))
faults = [
 ("01-film-force", "shaders/physics.wgsl", "    let xdot_sq = min(xdot, 0.0);\n    return vec2<real>(-(pair.sq * q) * xdot_sq, pair.ent * q);", "    q = q * 1.0001;\n    let xdot_sq = min(xdot, 0.0);\n    return vec2<real>(-(pair.sq * q) * xdot_sq, pair.ent * q);"),
 ("02-odte-first-diff-rust", "src/observe/moments.rs", "    acc.blk_d2 = acc.blk_d2 + d * d;", "    if i != 1 {\n        acc.blk_d2 = acc.blk_d2 + d * d;\n    }"),
 ("03-odte-first-diff-wgsl", "shaders/observe/moments.wgsl", "    (*acc).blk_d2 = (*acc).blk_d2 + d * d;", "    if i != 1u {\n        (*acc).blk_d2 = (*acc).blk_d2 + d * d;\n    }"),
 ("04-resume-recomputes", "src/job.rs", "                (Some(ck), done)\n", "                let _ = done;\n                (Some(ck), Default::default())\n"),
 ("05-sweep-direction", "src/report/columns.rs", '            Some(crate::config::Direction::Down) => "down",\n            _ => "up",', '            Some(crate::config::Direction::Down) => "up",\n            _ => "down",'),
 ("06-merge-drops-row", "src/report/merge.rs", "        for l in body {", "        for l in &body[..body.len().saturating_sub(1)] {"),
 ("07-min-film-zero-rust", "src/observe/moments.rs", "    acc.min_film = acc.min_film.min(film);", "    acc.min_film = R::zero();"),
 ("08-min-film-zero-wgsl", "shaders/observe/moments.wgsl", "    (*acc).min_film = min((*acc).min_film, film);", "    (*acc).min_film = 0.0;"),
 ("09-coulomb-sign-rust", "src/model/physics.rs", "                (sign_of(pair_new.u_s), sign_of(pair_old.u_s))", "                (-sign_of(pair_new.u_s), -sign_of(pair_old.u_s))"),
 ("10-coulomb-sign-wgsl", "shaders/physics.wgsl", "            var sg_new = sign_of(pair_new.u_s);\n            var sg_old = sign_of(pair_old.u_s);", "            var sg_new = -sign_of(pair_new.u_s);\n            var sg_old = -sign_of(pair_old.u_s);"),
 ("11-phase-advance-wgsl", "shaders/stepping/clock.wgsl", "    return select(sp.inc_sub, sp.inc_sub + 1u, over);", "    let off = select(0u, 1u, *carry == sp.inc_rem);\n    return select(sp.inc_sub, sp.inc_sub + 1u, over) + off;"),
 ("12-phase-advance-rust", "src/model/params.rs", "        if *carry >= substeps {\n            *carry -= substeps;\n            self.inc_sub + 1\n        } else {\n            self.inc_sub\n        }", "        let adv = if *carry >= substeps {\n            *carry -= substeps;\n            self.inc_sub + 1\n        } else {\n            self.inc_sub\n        };\n        adv + (*carry == self.inc_rem) as u32"),
 ("13-hermite-theta-wgsl", "shaders/stepping/events.wgsl", "    let units = real(rel) + real(frac) * PHASE_SCALE;", "    let units = real(rel);"),
 ("14-pitch-cut-dropped", "src/stepping/cuts.rs", "    if p.flags & FLAG_FRICTION != 0 {\n        for psi in reversals(p) {", "    if p.flags & FLAG_FRICTION != 0 && false {\n        for psi in reversals(p) {"),
 ("15-section-interval-wgsl", "shaders/stepping/mesh_locked.wgsl", "            poincare_add(row, sec, (*base).e, (*base).v, cycle_start && averaged);", "            poincare_add(row, sec, (*base).e, (*base).v, cycle_start && i > run.n_discard);"),
 ("16-orders-mean-kept-wgsl", "shaders/observe/orders.wgsl", "    let re = (a.tot[0] + a.blk[0]) - mean_s * (a.tot[2] + a.blk[2]);", "    let re = (a.tot[0] + a.blk[0]);"),
 ("17-crossing-at-start-wgsl", "shaders/stepping/events.wgsl", "                (*t).tgt_tau = select(at, tau0, qs == q0);", "                (*t).tgt_tau = tau0;"),
 ("18-crossing-region-rust", "src/stepping/events.rs", "    let entered = if below { lower.1 } else { upper.1 };", "    let entered = if below { upper.1 } else { lower.1 };"),
 ("19-end-state-wrong-lane", "src/engine/gpu_path.rs", "                        .get(j)\n", "                        .get((j + 1) % (end - start))\n"),
 ("20-end-clock-fraction-dropped-rust", "src/solver/lane.rs", "        if k > 0 {\n            clock.frac = 0;", "        if k < usize::MAX {\n            clock.frac = 0;"),
 ("21-plugin-reset-dropped-glue", "src/gpu/shader.rs", "{}        if x.index == 1u {{\\n", "{}        if x.index == 0u {{\\n"),
 ("22-plugin-window-length-rust", "src/solver/lane.rs", "            extra: extra.finish(win.average),", "            extra: extra.finish(total),"),
 ("23-frame-first-speed", "src/report/frame.rs", "w.put(values, cell(c.source, &lanes[*i], k, row));", "w.put(values, cell(c.source, &lanes[*i], 0, row));"),
 ("24-frame-f32-widened", "src/report/frame.rs", "            Kind::Real if f32 => ColumnKind::Real32,", "            Kind::Real if f32 && k != Kind::Real => ColumnKind::Real32,"),
 ("25-re-exit-at-start-rust", "src/stepping/events.rs", "        if c && t < hi && t > a {", "        if c && t < hi && t > a && false {"),
 ("26-shard-not-checked", "src/report/checkpoint.rs", "    if head[\"shard\"] != want[\"shard\"] {", "    if false && head[\"shard\"] != want[\"shard\"] {"),
 ("27-event-sign-test-never-fires", "src/branches/continuation.rs", "            if ta[k].is_finite() && tb[k].is_finite() && (ta[k] > 0.0) != (tb[k] > 0.0) {", "            if ta[k].is_finite() && tb[k].is_finite() && (ta[k] > 0.0) != (tb[k] > 0.0) && false {"),
 ("29-replay-wrong-period", "src/stepping/mesh_locked.rs", "            cycles: cycles.max(1),", "            cycles: cycles.max(1) + 1,"),
 ("30-corner-never-damped", "src/branches/continuation.rs", "const DAMPINGS: u32 = 6;", "const DAMPINGS: u32 = 0;"),
 ("31-tail-never-trimmed", "src/branches/mod.rs", "        let Some(k) = cut else {", "        let Some(k) = cut.filter(|_| false) else {"),
 ("32-key-into-wrong-field", "src/config/starts.rs", "        cfg.starts.rate_range = Some(range(", "        cfg.starts.dte_range = Some(range("),
 ("33-point-finish-orders-kept-wgsl", "shaders/integrate.wgsl", "            ord = orders_clear();\n", ""),
]
os.makedirs('tests/faults', exist_ok=True)
# only the patches made here: 28 (two hunks) is kept by hand
for name, *_ in faults:
    if os.path.exists(f'tests/faults/{name}.patch'): os.remove(f'tests/faults/{name}.patch')
for name, path, old, new in faults:
    s = open(path).read()
    n = s.count(old)
    if n != 1:
        sys.exit(f"{name}: {n} matches in {path}")
    open(path, 'w').write(s.replace(old, new))
    d = subprocess.run(['git', 'diff', '--', path], capture_output=True, text=True).stdout
    subprocess.run(['git', 'checkout', '--', path], check=True)
    open(f'tests/faults/{name}.patch', 'w').write(d)
    print(name, 'ok')
