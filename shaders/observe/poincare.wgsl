// The Poincaré section: twin of src/observe/poincare.rs. Each row (operating
// point) owns run.n_points slots of the ring and one scratch slot after
// them; the host reads the kept points back and finds the period.

@group(0) @binding(7) var<storage, read_write> sections: array<vec2<real>>;
@group(0) @binding(8) var<storage, read_write> section_counts: array<u32>;

// Branch-free: every call stores, a point that is not kept into the
// scratch slot (a conditional store in the hot loop costs lavapipe more
// than the store itself).
fn poincare_add(row: u32, count: ptr<function, u32>, e: real, v: real, keep: bool) {
    let slot = select(run.n_points, *count % run.n_points, keep);
    sections[row * (run.n_points + 1u) + slot] = vec2<real>(e, v);
    *count = *count + select(0u, 1u, keep);
}

fn poincare_finish(row: u32, count: u32) {
    section_counts[row] = count;
}
