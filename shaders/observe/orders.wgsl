// Mesh-order amplitudes: twin of src/observe/orders.rs. The orders are the
// pipeline constants ORDER_COUNT and ORDER_M0.. (m = 4k), so the products
// below fold to the few an order needs.

struct OrderAcc {
    tot: array<real, 4>,
    blk: array<real, 4>,
}

@group(0) @binding(9) var<storage, read_write> order_acc: array<OrderAcc>;
@group(0) @binding(10) var<storage, read_write> amps: array<real>;

override ORDER_COUNT: u32 = 0u;
override ORDER_M0: u32 = 0u;
override ORDER_M1: u32 = 0u;
override ORDER_M2: u32 = 0u;
override ORDER_M3: u32 = 0u;
override ORDER_M4: u32 = 0u;
override ORDER_M5: u32 = 0u;
override ORDER_M6: u32 = 0u;
override ORDER_M7: u32 = 0u;

fn quarter_phase(cycles: u32, psi: u32) -> u32 {
    return ((cycles & 3u) << 30u) | (psi >> 2u);
}

fn cmul(a: vec2<real>, b: vec2<real>) -> vec2<real> {
    return vec2<real>(a.x * b.x - a.y * b.y, a.x * b.y + a.y * b.x);
}

// z_{m/4} from the quarter-order phasor's powers of two
fn order_phasor(pow2: array<vec2<real>, 6>, m: u32) -> vec2<real> {
    var z = vec2<real>(1.0, 0.0);
    z = select(z, cmul(z, pow2[0]), (m & 1u) != 0u);
    z = select(z, cmul(z, pow2[1]), (m & 2u) != 0u);
    z = select(z, cmul(z, pow2[2]), (m & 4u) != 0u);
    z = select(z, cmul(z, pow2[3]), (m & 8u) != 0u);
    z = select(z, cmul(z, pow2[4]), (m & 16u) != 0u);
    z = select(z, cmul(z, pow2[5]), (m & 32u) != 0u);
    return z;
}

fn phasors(quarter: u32) -> array<vec2<real>, 6> {
    let sc = sincos_2pi(phase_real(quarter));
    var p: array<vec2<real>, 6>;
    p[0] = vec2<real>(sc.y, -sc.x);
    p[1] = vec2<real>(p[0].x * p[0].x - p[0].y * p[0].y, 2.0 * p[0].x * p[0].y);
    p[2] = vec2<real>(p[1].x * p[1].x - p[1].y * p[1].y, 2.0 * p[1].x * p[1].y);
    p[3] = vec2<real>(p[2].x * p[2].x - p[2].y * p[2].y, 2.0 * p[2].x * p[2].y);
    p[4] = vec2<real>(p[3].x * p[3].x - p[3].y * p[3].y, 2.0 * p[3].x * p[3].y);
    p[5] = vec2<real>(p[4].x * p[4].x - p[4].y * p[4].y, 2.0 * p[4].x * p[4].y);
    return p;
}

fn order_add(acc: OrderAcc, z: vec2<real>, i: u32, s: real) -> OrderAcc {
    var o = acc;
    o.blk[0] = o.blk[0] + s * z.x;
    o.blk[1] = o.blk[1] + s * z.y;
    o.blk[2] = o.blk[2] + z.x;
    o.blk[3] = o.blk[3] + z.y;
    if i % BLOCK == 0u {
        o.tot[0] = o.tot[0] + o.blk[0];
        o.tot[1] = o.tot[1] + o.blk[1];
        o.tot[2] = o.tot[2] + o.blk[2];
        o.tot[3] = o.tot[3] + o.blk[3];
        o.blk = array<real, 4>(0.0, 0.0, 0.0, 0.0);
    }
    return o;
}

// the orders' sums live in local copies during a dispatch segment
// (`OrderSet`), unrolled over the pipeline's ORDER_COUNT
struct OrderSet {
    a0: OrderAcc,
    a1: OrderAcc,
    a2: OrderAcc,
    a3: OrderAcc,
    a4: OrderAcc,
    a5: OrderAcc,
    a6: OrderAcc,
    a7: OrderAcc,
}

fn orders_load(inst: u32) -> OrderSet {
    var o: OrderSet;
    let b = inst * MAX_ORDERS;
    if ORDER_COUNT > 0u { o.a0 = order_acc[b]; }
    if ORDER_COUNT > 1u { o.a1 = order_acc[b + 1u]; }
    if ORDER_COUNT > 2u { o.a2 = order_acc[b + 2u]; }
    if ORDER_COUNT > 3u { o.a3 = order_acc[b + 3u]; }
    if ORDER_COUNT > 4u { o.a4 = order_acc[b + 4u]; }
    if ORDER_COUNT > 5u { o.a5 = order_acc[b + 5u]; }
    if ORDER_COUNT > 6u { o.a6 = order_acc[b + 6u]; }
    if ORDER_COUNT > 7u { o.a7 = order_acc[b + 7u]; }
    return o;
}

fn orders_store(inst: u32, o: OrderSet) {
    let b = inst * MAX_ORDERS;
    if ORDER_COUNT > 0u { order_acc[b] = o.a0; }
    if ORDER_COUNT > 1u { order_acc[b + 1u] = o.a1; }
    if ORDER_COUNT > 2u { order_acc[b + 2u] = o.a2; }
    if ORDER_COUNT > 3u { order_acc[b + 3u] = o.a3; }
    if ORDER_COUNT > 4u { order_acc[b + 4u] = o.a4; }
    if ORDER_COUNT > 5u { order_acc[b + 5u] = o.a5; }
    if ORDER_COUNT > 6u { order_acc[b + 6u] = o.a6; }
    if ORDER_COUNT > 7u { order_acc[b + 7u] = o.a7; }
}

fn orders_clear() -> OrderSet {
    var o: OrderSet;
    return o;
}

fn orders_add(o: ptr<function, OrderSet>, i: u32, s: real, cycles: u32, psi: u32) {
    let pow2 = phasors(quarter_phase(cycles, psi));
    if ORDER_COUNT > 0u { (*o).a0 = order_add((*o).a0, order_phasor(pow2, ORDER_M0), i, s); }
    if ORDER_COUNT > 1u { (*o).a1 = order_add((*o).a1, order_phasor(pow2, ORDER_M1), i, s); }
    if ORDER_COUNT > 2u { (*o).a2 = order_add((*o).a2, order_phasor(pow2, ORDER_M2), i, s); }
    if ORDER_COUNT > 3u { (*o).a3 = order_add((*o).a3, order_phasor(pow2, ORDER_M3), i, s); }
    if ORDER_COUNT > 4u { (*o).a4 = order_add((*o).a4, order_phasor(pow2, ORDER_M4), i, s); }
    if ORDER_COUNT > 5u { (*o).a5 = order_add((*o).a5, order_phasor(pow2, ORDER_M5), i, s); }
    if ORDER_COUNT > 6u { (*o).a6 = order_add((*o).a6, order_phasor(pow2, ORDER_M6), i, s); }
    if ORDER_COUNT > 7u { (*o).a7 = order_add((*o).a7, order_phasor(pow2, ORDER_M7), i, s); }
}

fn order_amp(a: OrderAcc, mean_s: real, scale: real) -> real {
    let re = (a.tot[0] + a.blk[0]) - mean_s * (a.tot[2] + a.blk[2]);
    let im = (a.tot[1] + a.blk[1]) - mean_s * (a.tot[3] + a.blk[3]);
    return scale * sqrt(re * re + im * im);
}

fn orders_finish(o: OrderSet, row: u32, mean_s: real, n: u32) {
    let scale = 2.0 / real(n);
    let b = row * ORDER_COUNT;
    if ORDER_COUNT > 0u { amps[b] = order_amp(o.a0, mean_s, scale); }
    if ORDER_COUNT > 1u { amps[b + 1u] = order_amp(o.a1, mean_s, scale); }
    if ORDER_COUNT > 2u { amps[b + 2u] = order_amp(o.a2, mean_s, scale); }
    if ORDER_COUNT > 3u { amps[b + 3u] = order_amp(o.a3, mean_s, scale); }
    if ORDER_COUNT > 4u { amps[b + 4u] = order_amp(o.a4, mean_s, scale); }
    if ORDER_COUNT > 5u { amps[b + 5u] = order_amp(o.a5, mean_s, scale); }
    if ORDER_COUNT > 6u { amps[b + 6u] = order_amp(o.a6, mean_s, scale); }
    if ORDER_COUNT > 7u { amps[b + 7u] = order_amp(o.a7, mean_s, scale); }
}
