//! `[starts]`: the initial states each grid point runs from. Start 0 is
//! static equilibrium (MODEL.md §2: DTE at its static value, at rest, ψ = 0);
//! the others fill the box `dte_range` × `rate_range` × `phase_range` by the
//! Halton sequence in bases 2, 3, 5 under a Cranley–Patterson rotation drawn
//! from the seed (a scrambled low-discrepancy sequence). The starts depend on
//! the config alone: the same on every backend, batch, chunk and shard.

use crate::config::Starts;
use crate::model::Physical;

/// A lane's initial state: deviation from static equilibrium, its rate, the
/// mesh phase (u32 fraction of a cycle), the clock's fraction and cycles
/// (zero for a config's starts; an end state handed back by
/// `engine::integrate` carries them on).
pub type Initial = crate::solver::Start<f64>;

/// The default box of a gear: DTE within ±0.15 b of static (±30 µm for the
/// reference gear, b = 200 µm: the size of the separated motion near the
/// primary resonance, ~5 µm, several times over, and far inside the
/// backlash), rate within ±0.125 b ω_n (±0.60 m/s: the rate of an
/// oscillation of that size at the natural frequency, 0.72 m/s, most of it).
pub fn default_ranges(phys: &Physical) -> ([f64; 2], [f64; 2]) {
    let d = phys.derived();
    let (de, dv) = (0.15 * d.b, 0.125 * d.b * d.omega_n);
    ([-de, de], [-dv, dv])
}

/// The radical inverse of i in base b.
pub fn halton(mut i: u64, b: u64) -> f64 {
    let (mut f, mut r) = (1.0, 0.0);
    while i > 0 {
        f /= b as f64;
        r += f * (i % b) as f64;
        i /= b;
    }
    r
}

/// splitmix64: the rotation of each dimension from the seed.
fn splitmix(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^ (x >> 31)
}

fn rotation(seed: u64, dim: u64) -> f64 {
    (splitmix(seed.wrapping_mul(3).wrapping_add(dim)) >> 11) as f64 / (1u64 << 53) as f64
}

/// The point u in [0, 1)³ of start i ≥ 1.
pub fn unit_point(seed: u64, i: u64) -> [f64; 3] {
    let mut u = [0.0; 3];
    for (d, b) in [2u64, 3, 5].into_iter().enumerate() {
        let x = halton(i, b) + rotation(seed, d as u64);
        u[d] = x - x.floor();
    }
    u
}

/// A mesh phase in cycles as the u32 the steppers carry (1 wraps to 0).
pub fn phase_u32(phase: f64) -> u32 {
    ((phase - phase.floor()) * 4294967296.0).round() as u64 as u32
}

/// The box of a config for a gear: its ranges, or the defaults.
pub fn ranges(st: &Starts, phys: &Physical) -> ([f64; 2], [f64; 2], [f64; 2]) {
    let (de, dv) = default_ranges(phys);
    (
        st.dte_range.unwrap_or(de),
        st.rate_range.unwrap_or(dv),
        st.phase_range,
    )
}

/// The initial states of one operating point.
pub fn initials(st: &Starts, phys: &Physical) -> Vec<Initial> {
    let (de, dv, dp) = ranges(st, phys);
    let lerp = |r: [f64; 2], x: f64| r[0] + x * (r[1] - r[0]);
    (0..st.count as u64)
        .map(|i| {
            if i == 0 {
                return Initial::default();
            }
            let u = unit_point(st.seed, i);
            Initial {
                e: lerp(de, u[0]),
                v: lerp(dv, u[1]),
                psi: phase_u32(lerp(dp, u[2])),
                ..Initial::default()
            }
        })
        .collect()
}
