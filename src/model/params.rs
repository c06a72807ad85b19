//! From the physical description of a gear pair to the per-instance constants
//! the physics reads (`Params`, one GPU buffer element per instance).

use super::real::Real;
use serde::{Deserialize, Serialize};

// The model switches of `Params::flags` (a pipeline constant on the GPU).
pub const FLAG_FILM: u32 = 1;
pub const FLAG_FRICTION: u32 = 2;
pub const FLAG_FOURIER: u32 = 4;
pub const FLAG_FILMS_BOTH: u32 = 8;
pub const FLAG_FILM_IN_CONTACT: u32 = 16;
/// every λ this instance can reach is below PHI_SERIES_BELOW (set by the
/// host from the geometry): Φ needs only its series
pub const FLAG_PHI_SERIES: u32 = 32;

/// Φ(λ) of MODEL.md §5. Below λ = 0.5 a polynomial, above it the closed
/// form, which loses eps/λ² to cancellation for small λ (6e-6 in f32 at the
/// spec's 0.1). The switch is that high so that the reference geometry
/// (λ <= 0.46) never leaves the polynomial: on a GPU, lanes on both sides of
/// a branch pay for both.
pub const PHI_SERIES_BELOW: f64 = 0.5;

/// The four models of the paper (Section 3).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Model {
    DNF,
    DWF,
    MNF,
    MWF,
}

impl Model {
    pub const ALL: [Model; 4] = [Model::DNF, Model::DWF, Model::MNF, Model::MWF];
    pub fn name(self) -> &'static str {
        match self {
            Model::DNF => "DNF",
            Model::DWF => "DWF",
            Model::MNF => "MNF",
            Model::MWF => "MWF",
        }
    }
    pub fn parse(s: &str) -> Option<Model> {
        Model::ALL.into_iter().find(|m| m.name() == s)
    }
    pub fn has_film(self) -> bool {
        matches!(self, Model::MNF | Model::MWF)
    }
    pub fn has_friction(self) -> bool {
        matches!(self, Model::DWF | Model::MWF)
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ContactProfile {
    /// s = p_b ψ, the default (MODEL.md §3)
    Exact,
    /// the paper's truncated Fourier series, L = 30
    Fourier30,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Films {
    Drive,
    Both,
}

/// Every physical scalar of `[gear]` and `[lubricant]`, SI units, with the
/// paper's reference values as defaults (MODEL.md §1).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Physical {
    pub teeth_pinion: f64,
    pub teeth_gear: f64,
    pub module: f64,
    pub pressure_angle_deg: f64,
    pub face_width: f64,
    pub base_radius_pinion: f64,
    pub base_radius_gear: f64,
    pub inertia_pinion: f64,
    pub inertia_gear: f64,
    /// total backlash 2b
    pub backlash: f64,
    pub mesh_stiffness: f64,
    pub contact_ratio: f64,
    pub damping_ratio: f64,
    pub torque: f64,
    pub friction: f64,
    /// s_p; None: contact_ratio * base pitch / 2
    pub pitch_point: Option<f64>,
    pub viscosity: f64,
    /// film width 2a
    pub film_width: f64,
    /// h_min
    pub roughness: f64,
}

/// The identity of a parameter set: every field's bits (a field added to
/// `Physical` must be added here: the pattern is exhaustive), so lanes that
/// share their parameters share what is derived from them.
pub type PhysKey = ([u64; 19], Options);

impl Physical {
    pub fn key(&self, opt: &Options) -> PhysKey {
        let Physical {
            teeth_pinion,
            teeth_gear,
            module,
            pressure_angle_deg,
            face_width,
            base_radius_pinion,
            base_radius_gear,
            inertia_pinion,
            inertia_gear,
            backlash,
            mesh_stiffness,
            contact_ratio,
            damping_ratio,
            torque,
            friction,
            pitch_point,
            viscosity,
            film_width,
            roughness,
        } = self;
        (
            [
                teeth_pinion.to_bits(),
                teeth_gear.to_bits(),
                module.to_bits(),
                pressure_angle_deg.to_bits(),
                face_width.to_bits(),
                base_radius_pinion.to_bits(),
                base_radius_gear.to_bits(),
                inertia_pinion.to_bits(),
                inertia_gear.to_bits(),
                backlash.to_bits(),
                mesh_stiffness.to_bits(),
                contact_ratio.to_bits(),
                damping_ratio.to_bits(),
                torque.to_bits(),
                friction.to_bits(),
                pitch_point.map_or(u64::MAX, f64::to_bits),
                viscosity.to_bits(),
                film_width.to_bits(),
                roughness.to_bits(),
            ],
            *opt,
        )
    }
}

impl Default for Physical {
    fn default() -> Self {
        Physical {
            teeth_pinion: 50.0,
            teeth_gear: 50.0,
            module: 0.003,
            pressure_angle_deg: 20.0,
            face_width: 0.02,
            base_radius_pinion: 0.07047,
            base_radius_gear: 0.07047,
            inertia_pinion: 7.875e-3,
            inertia_gear: 7.875e-3,
            backlash: 400e-6,
            mesh_stiffness: 462.1e6,
            contact_ratio: 1.75,
            damping_ratio: 0.09,
            torque: 150.0,
            friction: 0.05,
            pitch_point: None,
            viscosity: 0.25,
            film_width: 200e-6,
            roughness: 2e-6,
        }
    }
}

/// Model switches that are not physical scalars.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Options {
    pub model: Model,
    pub profile: ContactProfile,
    pub films: Films,
    pub film_in_contact: bool,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            model: Model::MWF,
            profile: ContactProfile::Exact,
            films: Films::Drive,
            film_in_contact: false,
        }
    }
}

/// Quantities derived once per instance (MODEL.md §1), in f64.
#[derive(Clone, Copy, Debug)]
pub struct Derived {
    pub base_pitch: f64,
    pub m_e: f64,
    pub damping: f64,
    pub k_pair: f64,
    pub static_deflection: f64,
    pub b: f64,
    pub pitch_point: f64,
    /// DTE at static equilibrium, b + T_d/(r_p k_m)
    pub dte_static: f64,
    /// the linear natural frequency sqrt(k_m / m_e) (rad/s): the scale of
    /// the DTE rate in the section, the Lyapunov norm and the start box
    pub omega_n: f64,
}

impl Physical {
    pub fn derived(&self) -> Derived {
        let phi = self.pressure_angle_deg.to_radians();
        let base_pitch = std::f64::consts::PI * self.module * phi.cos();
        let (ip, ig, rp, rg) = (
            self.inertia_pinion,
            self.inertia_gear,
            self.base_radius_pinion,
            self.base_radius_gear,
        );
        let m_e = ip * ig / (ip * rg * rg + ig * rp * rp);
        let static_deflection = self.torque / (rp * self.mesh_stiffness);
        let b = 0.5 * self.backlash;
        Derived {
            base_pitch,
            m_e,
            damping: 2.0 * self.damping_ratio * (self.mesh_stiffness * m_e).sqrt(),
            k_pair: self.mesh_stiffness / self.contact_ratio,
            static_deflection,
            b,
            pitch_point: self
                .pitch_point
                .unwrap_or(0.5 * self.contact_ratio * base_pitch),
            dte_static: b + static_deflection,
            omega_n: (self.mesh_stiffness / m_e).sqrt(),
        }
    }

    /// The largest λ = a / sqrt(R h) the film can see: h >= h_min, R at its
    /// smallest over the path of contact (with the fourier30 overshoot).
    pub fn max_film_lambda(&self) -> f64 {
        // 400 radii per call, and every lane's Params asks: remembered per
        // parameter set (a grid's lanes share a few), per thread, bounded
        thread_local! {
            static SEEN: std::cell::RefCell<std::collections::HashMap<[u64; 19], f64>> =
                Default::default();
        }
        let key = self.key(&Options::default()).0;
        if let Some(x) = SEEN.with(|m| m.borrow().get(&key).copied()) {
            return x;
        }
        let x = self.max_film_lambda_uncached();
        SEEN.with(|m| {
            let mut m = m.borrow_mut();
            if m.len() >= 1 << 16 {
                m.clear();
            }
            m.insert(key, x);
        });
        x
    }

    fn max_film_lambda_uncached(&self) -> f64 {
        let d = self.derived();
        let (r0p, r0g) = self.rho0();
        let mut r_min = f64::INFINITY;
        let n = 400;
        for i in 0..=n {
            let s = -0.1 * d.base_pitch
                + (self.contact_ratio + 0.2) * d.base_pitch * i as f64 / n as f64;
            let (rp, rg) = (r0p + s, r0g - s);
            if rp > 0.0 && rg > 0.0 {
                r_min = r_min.min(2.0 * rp * rg / (rp + rg));
            }
        }
        0.5 * self.film_width / (r_min * self.roughness).sqrt()
    }

    /// rho_p(s) = rho_p0 + s, rho_g(s) = rho_g0 - s
    pub fn rho0(&self) -> (f64, f64) {
        let t = self.pressure_angle_deg.to_radians().tan();
        let sp = self.derived().pitch_point;
        (
            self.base_radius_pinion * t - sp,
            self.base_radius_gear * t + sp,
        )
    }
}

/// Per-instance constants as the physics reads them; one element of the GPU
/// parameter buffer. Reals first, then an even number of u32, so the layout
/// has no padding for f32 or f64 and matches the WGSL struct `Params`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
pub struct Params<R> {
    pub inv_me: R,
    pub rp_over_ip: R,
    pub rg_over_ig: R,
    /// T_d / r_p
    pub f_static: R,
    pub r_p: R,
    pub b: R,
    pub delta_s: R,
    pub k_pair: R,
    pub c_damp: R,
    pub p_b: R,
    pub s_p: R,
    pub rho_p0: R,
    pub rho_g0: R,
    /// z_p / z_g = ω_g / ω_p
    pub gear_ratio: R,
    pub eta: R,
    pub w: R,
    /// half film width
    pub a: R,
    pub h_min: R,
    pub mu: R,
    /// |e| beyond this is divergence
    pub diverge_bound: R,
    pub flags: u32,
    /// double zone iff ψ (as u32 fraction of a cycle) < zone_u
    pub zone_u: u32,
    /// first entry of this instance's speeds in the speed table
    pub speed_first: u32,
    pub speed_count: u32,
    /// first row of this instance's metrics in the output buffer
    pub out_first: u32,
    pub _pad: u32,
}

// SAFETY: repr(C), R is f32 or f64 (sealed trait), 20 reals followed by 6 u32:
// no padding for either width (checked by the layout tests), every field Pod.
unsafe impl<R: Real> bytemuck::Zeroable for Params<R> {}
unsafe impl<R: Real> bytemuck::Pod for Params<R> {}

/// How far past the backlash DTE may go before an instance counts as
/// diverged: 50 static deflections beyond the flank is a tooth force ~50x the
/// load, far outside the model's validity, but never reached by a stable run.
/// Under a light load 50 deflections are too little room for a real impact
/// (at 0.5 N m, 7.7e-7 m: a stable back-flank contact at 4217 rpm, η = 1 Pa s,
/// counted as diverged), so the margin is at least half the backlash b/2
/// (a tooth force of k_m b/2, ~46 kN for the reference gear, still far
/// outside what a stable run reaches).
pub const DIVERGE_DEFLECTIONS: f64 = 50.0;

impl<R: Real> Params<R> {
    pub fn new(phys: &Physical, opt: &Options) -> Self {
        let d = phys.derived();
        let (rho_p0, rho_g0) = phys.rho0();
        let mut flags = 0;
        if opt.model.has_film() {
            flags |= FLAG_FILM;
        }
        if opt.model.has_friction() {
            flags |= FLAG_FRICTION;
        }
        if opt.profile == ContactProfile::Fourier30 {
            flags |= FLAG_FOURIER;
        }
        if opt.films == Films::Both {
            flags |= FLAG_FILMS_BOTH;
        }
        if opt.film_in_contact {
            flags |= FLAG_FILM_IN_CONTACT;
        }
        if opt.model.has_film() && phys.max_film_lambda() < PHI_SERIES_BELOW * (1.0 - 1e-9) {
            flags |= FLAG_PHI_SERIES;
        }
        let zone = (phys.contact_ratio - 1.0).clamp(0.0, 1.0);
        let zone_u = (zone * 4294967296.0).round().min(4294967295.0) as u32;
        Params {
            inv_me: R::c(1.0 / d.m_e),
            rp_over_ip: R::c(phys.base_radius_pinion / phys.inertia_pinion),
            rg_over_ig: R::c(phys.base_radius_gear / phys.inertia_gear),
            f_static: R::c(phys.torque / phys.base_radius_pinion),
            r_p: R::c(phys.base_radius_pinion),
            b: R::c(d.b),
            delta_s: R::c(d.static_deflection),
            k_pair: R::c(d.k_pair),
            c_damp: R::c(d.damping),
            p_b: R::c(d.base_pitch),
            s_p: R::c(d.pitch_point),
            rho_p0: R::c(rho_p0),
            rho_g0: R::c(rho_g0),
            gear_ratio: R::c(phys.teeth_pinion / phys.teeth_gear),
            eta: R::c(phys.viscosity),
            w: R::c(phys.face_width),
            a: R::c(0.5 * phys.film_width),
            h_min: R::c(phys.roughness),
            mu: R::c(phys.friction),
            diverge_bound: R::c(
                2.0 * d.b + (DIVERGE_DEFLECTIONS * d.static_deflection.abs()).max(0.5 * d.b),
            ),
            flags,
            zone_u,
            speed_first: 0,
            speed_count: 1,
            out_first: 0,
            _pad: 0,
        }
    }
}

/// Segments of a mesh cycle the mesh-locked schedule can hold (cuts per
/// cycle: ψ = 0, the zone edge, the pitch-point crossings; six at most for
/// the fourier30 profile, measured over contact ratios 1.2-1.99).
pub const MAX_SEG: usize = 8;

/// One entry of the speed table: what changes with the operating speed.
///
/// The mesh phase advances by 2^32 f_m dt per sample, a whole part I and a
/// fraction carried in a second u32 (a 64-bit phase whose upper half is the
/// phase): the sample clock and the mesh never drift apart, however long the
/// run. Substep j advances the phase by inc_sub or inc_sub + 1 (a carry every
/// time j inc_rem passes a multiple of the substep count), so n substeps add
/// up to I whatever n is, plus the fraction's carry on the first. A midpoint
/// is half its substep's advance (within 2^-32 of a cycle).
///
/// The mesh-locked schedule (`stepping::cuts`, filled by `with_cuts`): the
/// cycle's segments between cuts, segment k from `seg_start[k]` to the next
/// (the last to 2^32), integrated in `seg_steps[k]` equal steps, with
/// `seg_regime[k]` its zone and friction signs. Keyed by the cuts as well as
/// the speed, so lanes that share both share the entry.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
pub struct Speed<R> {
    /// pinion speed, rad/s
    pub omega_p: R,
    /// RK4 substep length dt / substeps (s)
    pub h: R,
    /// seconds per unit of the u32 phase, 1 / (2^32 f_m): a mesh-locked
    /// step's length from its integer phase advance
    pub h_unit: R,
    /// I / substeps: the mesh-phase advance of a substep, u32 fraction of a cycle
    pub inc_sub: u32,
    /// I mod substeps, spread over the substeps of a sample
    pub inc_rem: u32,
    /// the fraction of the sample's advance below one unit, times 2^32
    pub inc_frac: u32,
    /// I, the sample's whole advance
    pub inc_whole: u32,
    /// segments of the mesh-locked schedule (0: none built)
    pub n_seg: u32,
    pub seg_start: [u32; MAX_SEG],
    pub seg_steps: [u32; MAX_SEG],
    pub seg_regime: [u32; MAX_SEG],
    pub _pad: u32,
}

// SAFETY: as for Params: three reals then 30 u32, no padding for f32 or f64.
unsafe impl<R: Real> bytemuck::Zeroable for Speed<R> {}
unsafe impl<R: Real> bytemuck::Pod for Speed<R> {}

impl<R: Real> Speed<R> {
    pub fn new(rpm: f64, teeth_pinion: f64, dt: f64, substeps: u32) -> Self {
        let f_m = teeth_pinion * rpm / 60.0;
        // a sample advances the phase by less than a cycle: the sample step
        // is bounded far below a mesh period by the substep bound (§8)
        let exact = (f_m * dt * 4294967296.0).min(4294967295.0);
        let whole = exact.floor();
        let inc = whole as u32;
        let frac = ((exact - whole) * 4294967296.0).round().min(4294967295.0) as u32;
        Speed {
            omega_p: R::c(std::f64::consts::PI * rpm / 30.0),
            h: R::c(dt / substeps as f64),
            h_unit: R::c(1.0 / (f_m * 4294967296.0)),
            inc_sub: inc / substeps,
            inc_rem: inc % substeps,
            inc_frac: frac,
            inc_whole: inc,
            n_seg: 0,
            seg_start: [0; MAX_SEG],
            seg_steps: [0; MAX_SEG],
            seg_regime: [0; MAX_SEG],
            _pad: 0,
        }
    }

    /// Advances the phase's fraction by one sample; 1 when it wraps (the
    /// sample then advances the phase by one unit more). Twin of
    /// `sample_carry` in integrate.wgsl.
    pub fn sample_carry(&self, frac: &mut u32) -> u32 {
        let (f, wrapped) = frac.overflowing_add(self.inc_frac);
        *frac = f;
        wrapped as u32
    }

    /// The phase advance of the next substep; `carry` runs from 0 at the
    /// start of a sample. Twin of `substep_advance` in integrate.wgsl.
    pub fn substep_advance(&self, substeps: u32, carry: &mut u32) -> u32 {
        *carry += self.inc_rem;
        if *carry >= substeps {
            *carry -= substeps;
            self.inc_sub + 1
        } else {
            self.inc_sub
        }
    }
}
