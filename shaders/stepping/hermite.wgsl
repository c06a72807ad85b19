// The cubic Hermite interpolant over one step: twin of src/stepping/hermite.rs.

fn hermite(e0: real, v0: real, e1: real, v1: real, h: real, th: real) -> vec2<real> {
    let t2 = th * th;
    let t3 = t2 * th;
    let h00 = 2.0 * t3 - 3.0 * t2 + 1.0;
    let h10 = t3 - 2.0 * t2 + th;
    let h01 = 3.0 * t2 - 2.0 * t3;
    let h11 = t3 - t2;
    let d00 = 6.0 * t2 - 6.0 * th;
    let d10 = 3.0 * t2 - 4.0 * th + 1.0;
    let d11 = 3.0 * t2 - 2.0 * th;
    return vec2<real>(h00 * e0 + h10 * h * v0 + h01 * e1 + h11 * h * v1,
                      d00 * (e0 - e1) / h + d10 * v0 + d11 * v1);
}
