// The Poincaré section: twin of src/observe/poincare.rs. Each row (operating
// point) owns run.n_points slots of the ring; the host reads the kept points
// back and finds the period.

@group(0) @binding(7) var<storage, read_write> sections: array<vec2<real>>;
@group(0) @binding(8) var<storage, read_write> section_counts: array<u32>;

fn poincare_add(row: u32, count: ptr<function, u32>, e: real, v: real) {
    let slot = *count % run.n_points;
    sections[row * run.n_points + slot] = vec2<real>(e, v);
    *count = *count + 1u;
}

fn poincare_finish(row: u32, count: u32) {
    section_counts[row] = count;
}
