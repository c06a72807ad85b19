//! Shader source assembly (with the constants the twins share, generated
//! from the Rust side) and the loop-iteration budget.

use crate::model::Real;
use crate::model::params::MAX_SEG;
use crate::model::physics as ph;
use crate::observe::{moments, orders, plugins};
use crate::stepping::{Stepping, cuts, events};

/// The WGSL files, in the order they are concatenated: the physics, then
/// the stepping pieces, the observers, the kernel's entry points. Each is
/// the twin of the Rust module of the same name.
pub const FILES: [(&str, &str); 11] = [
    ("physics.wgsl", include_str!("../../shaders/physics.wgsl")),
    (
        "stepping/clock.wgsl",
        include_str!("../../shaders/stepping/clock.wgsl"),
    ),
    (
        "stepping/hermite.wgsl",
        include_str!("../../shaders/stepping/hermite.wgsl"),
    ),
    (
        "stepping/events.wgsl",
        include_str!("../../shaders/stepping/events.wgsl"),
    ),
    (
        "stepping/sample_locked.wgsl",
        include_str!("../../shaders/stepping/sample_locked.wgsl"),
    ),
    (
        "stepping/mesh_locked.wgsl",
        include_str!("../../shaders/stepping/mesh_locked.wgsl"),
    ),
    (
        "observe/moments.wgsl",
        include_str!("../../shaders/observe/moments.wgsl"),
    ),
    (
        "observe/poincare.wgsl",
        include_str!("../../shaders/observe/poincare.wgsl"),
    ),
    (
        "observe/orders.wgsl",
        include_str!("../../shaders/observe/orders.wgsl"),
    ),
    (
        "observe/lyapunov.wgsl",
        include_str!("../../shaders/observe/lyapunov.wgsl"),
    ),
    (
        "integrate.wgsl",
        include_str!("../../shaders/integrate.wgsl"),
    ),
];

/// Every constant the WGSL shares with Rust, by its name on both sides and
/// its value: written into the header, so the twins cannot disagree
/// (tests/layout.rs checks that no WGSL file defines them again).
pub fn shared_constants() -> Vec<(&'static str, u32)> {
    vec![
        ("FLAG_FILM", ph::FLAG_FILM),
        ("FLAG_FRICTION", ph::FLAG_FRICTION),
        ("FLAG_FOURIER", ph::FLAG_FOURIER),
        ("FLAG_FILMS_BOTH", ph::FLAG_FILMS_BOTH),
        ("FLAG_FILM_IN_CONTACT", ph::FLAG_FILM_IN_CONTACT),
        ("FLAG_PHI_SERIES", ph::FLAG_PHI_SERIES),
        ("CONTACT_DRIVE", ph::CONTACT_DRIVE),
        ("CONTACT_APART", ph::CONTACT_APART),
        ("CONTACT_BACK", ph::CONTACT_BACK),
        ("STATUS_NOT_RUN", moments::STATUS_NOT_RUN),
        ("STATUS_OK", moments::STATUS_OK),
        ("STATUS_DIVERGED", moments::STATUS_DIVERGED),
        ("BLOCK", moments::BLOCK),
        ("LANE_RUNNING", super::layout::LANE_RUNNING),
        ("COUNTER_CAPPED_STEPS", super::layout::COUNTER_CAPPED_STEPS),
        (
            "COUNTER_ZERO_TIME_LEGS",
            super::layout::COUNTER_ZERO_TIME_LEGS,
        ),
        (
            "COUNTER_LANES_FINISHED",
            super::layout::COUNTER_LANES_FINISHED,
        ),
        (
            "COUNTER_FEWEST_SAMPLES",
            super::layout::COUNTER_FEWEST_SAMPLES,
        ),
        ("COUNTER_DRIVER_CUTS", super::layout::COUNTER_DRIVER_CUTS),
        ("COUNTER_STALLED", super::layout::COUNTER_STALLED),
        ("LANE_DONE", super::layout::LANE_DONE),
        ("LANE_DIVERGED", super::layout::LANE_DIVERGED),
        ("MAX_SEG", MAX_SEG as u32),
        ("MAX_ORDERS", orders::MAX_ORDERS as u32),
        ("REGIME_DOUBLE", cuts::REGIME_DOUBLE),
        ("REGIME_SIGN_NEW_SHIFT", cuts::REGIME_SIGN_NEW_SHIFT),
        ("REGIME_SIGN_OLD_SHIFT", cuts::REGIME_SIGN_OLD_SHIFT),
        ("FILM_FORCED", ph::FILM_FORCED),
        ("FILM_SAT_DRIVE", ph::FILM_SAT_DRIVE),
        ("FILM_SAT_BACK", ph::FILM_SAT_BACK),
        ("REGION_FROM_STATE", events::REGION_FROM_STATE),
        ("REGION_SAT_DRIVE", events::REGION_SAT_DRIVE),
        ("REGION_SAT_BACK", events::REGION_SAT_BACK),
        ("PENDING", events::PENDING),
        ("CROSSING_CAP", events::CROSSING_CAP),
        ("FILM_LEGS_PER_SAMPLE", events::FILM_LEGS_PER_SAMPLE),
    ]
}

/// The header: `real` (f32 or f64, and with it `WIDE` as `Real::WIDE`),
/// REAL_MAX, the phase scale, the shared constants.
pub fn header<R: Real>() -> String {
    let (max, eps) = if R::WGSL == "f32" {
        ("3.40282346638528859812e38", "1.1920928955078125e-7")
    } else {
        ("1.7976931348623157e308", "2.220446049250313e-16")
    };
    let mut h = format!(
        "alias real = {};\nconst REAL_MAX: real = {max};\n// the machine epsilon of `real` (Real::epsilon)\nconst REAL_EPSILON: real = {eps};\nconst WIDE: bool = {};\n// 2^-32: a u32 phase unit in cycles\nconst PHASE_SCALE: real = {:e};\n// a θ beyond any step: no crossing\nconst NO_CROSSING: real = {:?};\n// a bound that is never crossed\nconst NO_BOUND: real = {:e};\n// the gap a film's sub-leg may travel\nconst FILM_LEG_FRACTION: real = {:?};\n",
        R::WGSL,
        R::WIDE,
        ph::PHASE_SCALE,
        events::NO_CROSSING,
        events::NO_BOUND,
        events::FILM_LEG_FRACTION
    );
    h += &format!(
        "// a crossing's Newton iterations at most (events.rs)\nconst CROSSING_ITERATIONS: u32 = {}u;\n",
        events::CROSSING_ITERATIONS[R::WIDE as usize]
    );
    for (name, value) in shared_constants() {
        h += &format!("const {name}: u32 = {value}u;\n");
    }
    h
}

/// The full kernel source for one precision and one stepping: the header,
/// the files, the plug-in observers with their glue, the stepping's glue and
/// the lane loop's count of its SIMD group's iterations (`group_glue`).
pub fn source<R: Real>(stepping: Stepping, subgroups: bool) -> String {
    let mut s = header::<R>();
    for (name, text) in FILES {
        s += &format!("\n// ==== {name} ====\n{text}");
    }
    s + &plugin_glue::<R>() + &stepping_glue(stepping) + &group_glue(subgroups)
}

/// Loop iterations the lane loop counts for one of its own iterations (the
/// iteration, its exit test, one to spare), beside its inner loop's.
pub const LANE_LOOP_COST: u32 = 3;

/// `group_max(x)`: the most of `x` over the lanes of the invocation's SIMD
/// group that run this call, which is how many iterations the group took
/// of a loop each lane took `x` of (integrate.wgsl `lane_run`), and
/// `newton_iterations`, a crossing's refinement (events.wgsl). With
/// subgroup operations (`runner::Budget::Counted`), `subgroupMax` and the
/// refinement as a loop: the lane loop counts its group's iterations, the
/// refinement's too, and ends a dispatch before the budget. Without them
/// (`Budget::Chunked`: wgpu's GL backend, GEARLUBE_CHUNKED=1) the lane's own
/// `x`, unused, and the refinement unrolled: the chunk alone keeps a
/// dispatch under the cap. (naga takes the subgroup built-ins without
/// WGSL's `enable subgroups;`, which it rejects as not yet implemented, and
/// asks the device for the subgroup capability instead.)
pub fn group_glue(subgroups: bool) -> String {
    let (max, newton) = if subgroups {
        ("subgroupMax(x)", "newton_loop")
    } else {
        ("x", "newton_unrolled")
    };
    format!(
        "\n// ==== the SIMD group's loop count (generated by src/gpu/shader.rs) ====\n\
         const LANE_LOOP_COST: u32 = {LANE_LOOP_COST}u;\n\
         const REFINE_LOOP: bool = {subgroups};\n\
         fn group_max(x: u32) -> u32 {{\n    return {max};\n}}\n\
         fn newton_iterations(x: Refine, g: Guard) -> Refine {{\n    return {newton}(x, g);\n}}\n"
    )
}

/// The stepping a kernel module runs. The lane loop (`lane_run`) calls
/// `segment_start` and `leg_step`; here they forward to the scheme's own
/// (`sl_`, stepping/sample_locked.wgsl; `ml_`, stepping/mesh_locked.wgsl),
/// and `MESH_LOCKED` says which. One module per stepping, because a
/// software driver inlines every call of an entry point before it folds
/// constants: with both schemes behind one branch, each pipeline compiled
/// both, and a run started 0.3–0.5 s later on lavapipe (a 20-sample
/// `bench`: 0.70–0.93 s against 0.39–0.57 s).
pub fn stepping_glue(stepping: Stepping) -> String {
    let (mesh, pre, aux) = match stepping {
        Stepping::SampleLocked => (false, "sl", "sub"),
        Stepping::MeshLocked => (true, "ml", "next"),
    };
    let sp = if mesh { "sp" } else { "*sp" };
    format!(
        "\n// ==== the stepping: {name} (generated by src/gpu/shader.rs) ====\n\
         const MESH_LOCKED: bool = {mesh};\n\
         fn segment_start(p: Params, sp: Speed, t: ptr<function, Track>, base: ptr<function, Traj>, sh: ptr<function, Traj>, clock: ptr<function, Clock>, next: ptr<function, Clock>, sub: ptr<function, Substep>, sum: ptr<function, real>, in_discard: bool) {{\n    \
         {pre}_segment_start(p, sp, t, base, sh, clock, {aux}, sum, in_discard);\n}}\n\
         fn leg_step(p: Params, sp: ptr<function, Speed>, t: ptr<function, Track>, base: ptr<function, Traj>, sh: ptr<function, Traj>, clock: ptr<function, Clock>, next: ptr<function, Clock>, sub: ptr<function, Substep>, acc: ptr<function, Acc>, sec: ptr<function, u32>, sum: ptr<function, real>, capped: ptr<function, vec2<u32>>, i: u32, total: u32, row: u32, inv_wn: real) -> bool {{\n    \
         return {pre}_leg_step(p, {sp}, t, base, sh, clock, {aux}, acc, sec, sum, capped, i, total, row, inv_wn);\n}}\n",
        name = stepping.name()
    )
}

/// The plug-in observers (`observe::plugins`) in the kernel: their sizes
/// as constants, their files, and the four functions the lane loops call
/// (`plugins_load`/`_store` between dispatches, `plugins_add` per averaged
/// sample, `plugins_finish` into the row). Generated, because the set is
/// the registry's; straight-line code (no loops: the loop cap), each
/// plug-in behind its bit of the `PLUGINS` pipeline constant, so a run
/// without it compiles it out. Every registered plug-in has a fixed place
/// in the per-lane and per-row buffers (`plugins::offsets`).
pub fn plugin_glue<R: Real>() -> String {
    let all = plugins::all::<R>();
    let off = plugins::offsets();
    let mut s = format!(
        "\n// ==== observe/plugins (generated by src/gpu/shader.rs) ====\n\
         // the plug-ins switched on, bit i: the registry's i-th\n\
         override PLUGINS: u32 = 0u;\n\
         struct Seen {{\n    index: u32,\n    e: real,\n    v: real,\n    psi: u32,\n    cycles: u32,\n    contact: u32,\n}}\n\
         const PLUGIN_STATE: u32 = {}u;\nconst PLUGIN_COLUMNS: u32 = {}u;\n\
         @group(0) @binding(14) var<storage, read_write> plugin_lanes: array<real>;\n\
         @group(0) @binding(15) var<storage, read_write> plugin_rows: array<real>;\n",
        off.state, off.columns
    );
    for p in &all {
        let up = p.name().to_uppercase();
        s += &format!(
            "const {up}_STATE: u32 = {}u;\nconst {up}_COLUMNS: u32 = {}u;\n",
            p.state_len(),
            p.columns().len()
        );
    }
    for (name, text) in plugins::WGSL {
        s += &format!("\n// ==== observe/plugins/{name}.wgsl ====\n{text}");
    }
    let on = |i: usize| format!("    if (PLUGINS & {}u) != 0u {{\n", 1u32 << i);
    let mut fields = String::new();
    let (mut load, mut store, mut add, mut finish) =
        (String::new(), String::new(), String::new(), String::new());
    for (i, p) in all.iter().enumerate() {
        let (name, up) = (p.name(), p.name().to_uppercase());
        let (so, co) = off.each[i];
        fields += &format!("    p{i}: array<real, {up}_STATE>,\n");
        load += &on(i);
        store += &on(i);
        for k in 0..p.state_len() {
            load += &format!("        s.p{i}[{k}] = plugin_lanes[b + {}u];\n", so + k);
            store += &format!("        plugin_lanes[b + {}u] = s.p{i}[{k}];\n", so + k);
        }
        load += "    }\n";
        store += "    }\n";
        add += &format!(
            "{}        if x.index == 1u {{\n            (*s).p{i} = {name}_reset();\n        }}\n        (*s).p{i} = {name}_add((*s).p{i}, x);\n    }}\n",
            on(i)
        );
        finish += &format!("{}        let o{i} = {name}_finish(s.p{i}, n);\n", on(i));
        for k in 0..p.columns().len() {
            finish += &format!("        plugin_rows[b + {}u] = o{i}[{k}];\n", co + k);
        }
        finish += "    }\n";
    }
    if all.is_empty() {
        fields += "    none: u32,\n";
    }
    s += &format!(
        "\nstruct Plugins {{\n{fields}}}\n\n\
         fn plugins_load(inst: u32) -> Plugins {{\n    var s: Plugins;\n    let b = inst * PLUGIN_STATE;\n{load}    return s;\n}}\n\n\
         fn plugins_store(inst: u32, s: Plugins) {{\n    let b = inst * PLUGIN_STATE;\n{store}}}\n\n\
         fn plugins_add(s: ptr<function, Plugins>, x: Seen) {{\n{add}}}\n\n\
         fn plugins_finish(s: Plugins, row: u32, n: u32) {{\n    let b = row * PLUGIN_COLUMNS;\n{finish}}}\n"
    );
    s
}

/// Mesa's llvmpipe/lavapipe stop an invocation silently after 65,535 loop
/// iterations in total, all loops counted, nested ones included
/// (GPU-NOTES.md). A dispatch stays below this, leaving room for the loop
/// entries and exits that may be counted too.
pub const LOOP_CAP: u64 = 65_535;
pub const LOOP_BUDGET: u64 = 60_000;

/// What a dispatch's loop count depends on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct LoopShape {
    pub substeps: u32,
    /// mesh-locked: the most cuts in any one sample interval of the batch
    /// (`stepping::cuts`), else None (sample-locked)
    pub mesh_cuts: Option<u32>,
    /// contact events located: a step takes up to `events::LEGS_PER_STEP`
    /// legs
    pub located: bool,
}

/// Loop iterations one sample costs in `integrate`, as lavapipe counts them
/// (every loop costs its iterations plus one for the exit test: examples/
/// capprobe.rs, Mesa 22.3.6). The lane loop takes one leg per iteration,
/// the shadow's in the same iterations as the instance's. Sample-locked,
/// contact events stepped: a leg is a substep, `substeps` per sample.
/// Mesh-locked: a sample interval holds at most substeps + E + 1 steps (E
/// the cuts in it, one more for a piece cut short by a speed change), plus
/// the loop's exit test: substeps + E + 2 (measured by capprobe, checked in
/// tests/gpu_kernel.rs). Contact events located, the worst case: every
/// step takes `LEGS_PER_STEP` legs and one more for a sub-leg it ends in,
/// and a sample interval `FILM_LEGS_PER_SAMPLE` sub-legs of the film's near
/// zone besides (each at least 1/64 of it: `events::film_leg_end`).
pub fn loop_iterations_per_sample(shape: LoopShape) -> u64 {
    let legs = events::LEGS_PER_STEP as u64 + 1;
    let film = events::FILM_LEGS_PER_SAMPLE as u64;
    let n = shape.substeps as u64;
    match (shape.mesh_cuts, shape.located) {
        (None, false) => n,
        (Some(cuts), false) => n + cuts as u64 + 3,
        (None, true) => n * legs + film + 2,
        (Some(cuts), true) => (n + cuts as u64 + 1) * legs + film + 2,
    }
}

/// The most loop iterations one sample can take as a counted kernel counts
/// them (`Run.sample_cost`, `runner::Budget::Counted`): with contact events
/// located, each lane-loop iteration also runs the refinements of its two
/// legs (the instance's, the shadow's) as loops of up to
/// `CROSSING_ITERATIONS` iterations and the exit each (events.wgsl
/// `newton_loop`).
pub fn counted_iterations_per_sample(shape: LoopShape, wide: bool) -> u64 {
    let per = loop_iterations_per_sample(shape);
    if shape.located {
        per * (1 + 2 * (events::CROSSING_ITERATIONS[wide as usize] as u64 + 1))
    } else {
        per
    }
}

/// Loop iterations of one dispatch of `chunk` samples: the samples, plus the
/// segment loop (an iteration and the two inner loops' exit tests per
/// segment, at most two segments per operating point and one more at each
/// end). `samples_per_point` = discard + average.
pub fn loop_iterations(chunk: u32, shape: LoopShape, samples_per_point: u32) -> u64 {
    let segments = 2 * (chunk as u64).div_ceil(samples_per_point.max(1) as u64) + 2;
    chunk as u64 * loop_iterations_per_sample(shape) + 3 * segments
}

/// The largest samples-per-dispatch that stays within the budget (0: not
/// even one sample fits, the substeps must come down).
pub fn max_chunk(shape: LoopShape, samples_per_point: u32) -> u32 {
    let mut c = (LOOP_BUDGET / loop_iterations_per_sample(shape)) as u32;
    while c > 0 && loop_iterations(c, shape, samples_per_point) > LOOP_BUDGET {
        c -= (c / 64).max(1);
    }
    c
}

/// The sample-locked shape, contact events stepped.
pub fn sample_locked(substeps: u32) -> LoopShape {
    LoopShape {
        substeps,
        mesh_cuts: None,
        located: false,
    }
}
