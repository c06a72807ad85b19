//! Transcendental functions written out as polynomials, twin of the helpers
//! at the top of `shaders/physics.wgsl`.
//!
//! Why not the built-ins: on lavapipe WGSL's f64 `cos` returns NaN
//! (GPU-NOTES.md), and drivers round f32 transcendentals differently. Only
//! `sqrt` and arithmetic are trusted on every adapter, so the kernel uses these
//! and the CPU uses the very same code, which keeps the two sides comparable
//! term by term. Accuracy is f64-grade (tested against std to ~1e-15).

use super::real::Real;

/// arctan(x) for x >= 0.
///
/// Reduce to [0, 1] by atan(x) = pi/2 - atan(1/x), halve the angle twice with
/// atan(t) = 2 atan(t / (1 + sqrt(1 + t^2))) so |t| <= tan(pi/16) ~ 0.199, then
/// 12 Taylor terms: the first omitted term is t^25/25 ~ 1e-19.
pub fn atan_pos<R: Real>(x: R) -> R {
    let one = R::one();
    let big = x > one;
    let mut t = if big { one / x } else { x };
    t = t / (one + (one + t * t).sqrt());
    t = t / (one + (one + t * t).sqrt());
    let z = t * t;
    // Horner over z of sum_{k=0..11} (-1)^k z^k / (2k+1)
    let mut p = R::c(-1.0 / 23.0);
    p = p * z + R::c(1.0 / 21.0);
    p = p * z + R::c(-1.0 / 19.0);
    p = p * z + R::c(1.0 / 17.0);
    p = p * z + R::c(-1.0 / 15.0);
    p = p * z + R::c(1.0 / 13.0);
    p = p * z + R::c(-1.0 / 11.0);
    p = p * z + R::c(1.0 / 9.0);
    p = p * z + R::c(-1.0 / 7.0);
    p = p * z + R::c(1.0 / 5.0);
    p = p * z + R::c(-1.0 / 3.0);
    p = p * z + one;
    let a = R::c(4.0) * t * p;
    if big {
        R::c(std::f64::consts::FRAC_PI_2) - a
    } else {
        a
    }
}

/// k[0] z^8 + k[1] z^7 + ... + k[8] by Horner's rule (the kernel's
/// `horner8`, unrolled there for lavapipe's loop cap).
fn horner8<R: Real>(z: R, k: [f64; 9]) -> R {
    k[1..].iter().fold(R::c(k[0]), |s, &a| s * z + R::c(a))
}

/// (sin, cos) of 2 pi psi for psi in [0, 1].
///
/// The quadrant comes from psi itself (exact: psi - q/4 has no rounding), so
/// the polynomials only ever see |theta| <= pi/4, where 9 Taylor terms leave
/// less than 1e-19.
pub fn sincos_2pi<R: Real>(psi: R) -> (R, R) {
    let q = (R::c(4.0) * psi + R::c(0.5)).floor();
    let th = R::c(2.0 * std::f64::consts::PI) * (psi - q * R::c(0.25));
    let z = th * th;
    // 1/17!, 1/15!, ... and 1/18!, 1/16!, ...: the Taylor terms, highest first
    let s = th
        * horner8(
            z,
            [
                1.0 / 355687428096000.0,
                -1.0 / 1307674368000.0,
                1.0 / 6227020800.0,
                -1.0 / 39916800.0,
                1.0 / 362880.0,
                -1.0 / 5040.0,
                1.0 / 120.0,
                -1.0 / 6.0,
                1.0,
            ],
        );
    let c = R::one()
        - horner8(
            z,
            [
                1.0 / 6402373705728000.0,
                -1.0 / 20922789888000.0,
                1.0 / 87178291200.0,
                -1.0 / 479001600.0,
                1.0 / 3628800.0,
                -1.0 / 40320.0,
                1.0 / 720.0,
                -1.0 / 24.0,
                0.5,
            ],
        ) * z;
    let qi = q.to_u32().unwrap_or(0);
    let (s, c) = if qi & 1 == 1 { (c, -s) } else { (s, c) };
    if qi & 2 == 2 { (-s, -c) } else { (s, c) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atan_matches_std() {
        let mut worst = 0.0f64;
        for i in 0..20000 {
            let x = 10f64.powf(-3.0 + 7.0 * i as f64 / 20000.0);
            let r = (atan_pos(x) - x.atan()).abs() / x.atan();
            worst = worst.max(r);
        }
        assert!(worst < 2e-15, "worst relative error {worst}");
    }

    #[test]
    fn sincos_matches_std() {
        let mut worst = 0.0f64;
        for i in 0..=20000 {
            let psi = i as f64 / 20000.0;
            let (s, c) = sincos_2pi(psi);
            let th = 2.0 * std::f64::consts::PI * psi;
            worst = worst.max((s - th.sin()).abs()).max((c - th.cos()).abs());
        }
        assert!(worst < 2e-15, "worst absolute error {worst}");
    }
}
