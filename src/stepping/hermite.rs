//! The cubic Hermite interpolant over one step, twin of
//! shaders/stepping/hermite.wgsl: DTE from its values and rates at the
//! step's ends, the rate as that cubic's derivative. Where the samples
//! t = n dt fall between mesh-locked steps, and where a cycle starts inside a
//! sample-locked one. (Only states, no accelerations: at a cut the
//! acceleration jumps, and the one a stepper carries at a step's end is
//! already the next segment's.)

use crate::model::Real;

/// (e, v) at the fraction θ in [0, 1] of a step of length h.
pub fn hermite<R: Real>(e0: R, v0: R, e1: R, v1: R, h: R, th: R) -> (R, R) {
    let one = R::one();
    let two = R::c(2.0);
    let three = R::c(3.0);
    let six = R::c(6.0);
    let t2 = th * th;
    let t3 = t2 * th;
    let h00 = two * t3 - three * t2 + one;
    let h10 = t3 - two * t2 + th;
    let h01 = three * t2 - two * t3;
    let h11 = t3 - t2;
    // d/dθ of h00 (= -d/dθ of h01), h10, h11
    let d00 = six * t2 - six * th;
    let d10 = three * t2 - R::c(4.0) * th + one;
    let d11 = three * t2 - two * th;
    (
        h00 * e0 + h10 * h * v0 + h01 * e1 + h11 * h * v1,
        d00 * (e0 - e1) / h + d10 * v0 + d11 * v1,
    )
}
