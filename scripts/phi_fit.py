#!/usr/bin/env python3
"""Coefficients of the polynomial behind film_phi_series (src/model/physics.rs,
shaders/physics.wgsl): Phi(lam) = lam^3 P(lam^2) for lam <= 0.5, P the
Chebyshev interpolant of Phi/lam^3 on z = lam^2 in [0, 1/4], computed with
50-digit arithmetic. Needs mpmath (pip install mpmath); not part of the build.

Phi(lam) = (lam (lam^2 - 1) + (lam^2 + 1)^2 atan(lam)) / (lam^2 + 1)^2
(MODEL.md section 5). Phi/lam^3 is analytic except at lam = +-i (z = -1), so
the interpolant's error falls like 17.9^-n: degree 7 reaches 1.8e-9 relative
(f32), degree 15 3e-19 (f64), where the Taylor series needs 16 and 32 terms.
"""
import mpmath as mp

mp.mp.dps = 50


def phi(lam):
    w = lam * lam + 1
    return (lam * (lam * lam - 1) + w * w * mp.atan(lam)) / (w * w)


def p_of_z(z):
    if z == 0:
        return mp.mpf(8) / 3
    lam = mp.sqrt(z)
    return phi(lam) / lam**3


def main():
    quarter = mp.mpf(1) / 4
    p_min = p_of_z(quarter)  # P decreases on [0, 1/4]: this is its smallest value
    for name, n in (("PHI_F32", 8), ("PHI_F64", 16)):
        coeffs, err = mp.chebyfit(p_of_z, [0, quarter], n, error=True)
        coeffs = coeffs[::-1]  # lowest degree first
        print(f"// {name}: degree {n - 1}, max relative error {mp.nstr(err / p_min, 3)}")
        for c in coeffs:
            print(f"    {mp.nstr(c, 25)},")


if __name__ == "__main__":
    main()
