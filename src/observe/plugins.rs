//! Plug-in observers: a diagnostic beyond the built-in four that costs one
//! Rust file here (`plugins/<name>.rs`), its WGSL twin
//! (`shaders/observe/plugins/<name>.wgsl`) and one line in `registry!`
//! below. The engine does the rest on both backends: the per-lane state
//! kept between dispatches, the reset before each averaging window, the
//! columns in the CSV, Parquet, checkpoint and manifest, the
//! `[diagnostics] observers` config key that switches it on. Off, it is
//! compiled out of the kernel (a pipeline constant) and writes nothing.
//!
//! An observer sees every averaged sample of an operating point (`Seen`)
//! and is pure: `reset` gives the state before the first sample, `add`
//! folds one sample into it, `finish` turns it into the row's columns. The
//! state is `STATE` reals and the row `COLUMNS` reals of the run's
//! precision: the host generates `<NAME>_STATE` and `<NAME>_COLUMNS` for
//! the WGSL twin from `state_len` and `columns`, so the sizes are written
//! once. The WGSL functions take and return values (`array<real, ..>`), and
//! must have no loops: every loop iteration counts toward the software
//! driver's per-dispatch cap, which the chunk sizing does not know of
//! (tests/layout.rs checks).

use crate::model::Real;

/// One averaged sample, as an observer sees it on either backend.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Seen<R> {
    /// 1-based within the averaging window
    pub index: u32,
    /// DTE deviation from static equilibrium (m) and its rate (m/s)
    pub e: R,
    pub v: R,
    /// the sample's mesh phase (u32 units of a cycle) and whole cycles
    pub psi: u32,
    pub cycles: u32,
    /// `model::physics::CONTACT_*` at the sample
    pub contact: u32,
}

/// A plug-in observer. Its WGSL twin defines `<name>_reset() -> array<real,
/// <NAME>_STATE>`, `<name>_add(s, x: Seen) -> array<real, <NAME>_STATE>` and
/// `<name>_finish(s, n: u32) -> array<real, <NAME>_COLUMNS>`, the same
/// arithmetic in the same order.
pub trait Plugin<R: Real>: Sync {
    /// its `[diagnostics] observers` name, file names and WGSL prefix
    fn name(&self) -> &'static str;
    /// reals of state per lane
    fn state_len(&self) -> usize;
    /// its result columns, in order (their names in the CSV)
    fn columns(&self) -> &'static [&'static str];
    fn reset(&self, s: &mut [R]);
    fn add(&self, s: &mut [R], x: &Seen<R>);
    /// `n`: the samples of the window
    fn finish(&self, s: &[R], n: u32, out: &mut [R]);
}

/// Declares the plug-ins (their modules, the list, their WGSL), one line
/// each: `module::Type,`.
macro_rules! registry {
    ($($module:ident :: $ty:ident),* $(,)?) => {
        $(pub mod $module;)*

        /// Every plug-in, in registry order (the order of their columns and
        /// of the bits of the kernel's `PLUGINS` constant).
        pub fn all<R: Real>() -> Vec<&'static dyn Plugin<R>> {
            vec![$(&$module::$ty as &'static dyn Plugin<R>),*]
        }

        /// Their WGSL twins, in the same order: (name, source).
        pub const WGSL: &[(&str, &str)] = &[$((
            stringify!($module),
            include_str!(concat!("../../shaders/observe/plugins/", stringify!($module), ".wgsl")),
        )),*];
    };
}

registry! {
    rate::Rate,
}

/// The registered names, for the config's messages.
pub fn names() -> Vec<&'static str> {
    all::<f64>().iter().map(|p| p.name()).collect()
}

/// The `PLUGINS` bit mask of the enabled names (each a registered name:
/// the config checked them).
pub fn mask(enabled: &[String]) -> u32 {
    all::<f64>()
        .iter()
        .enumerate()
        .filter(|(_, p)| enabled.iter().any(|e| e == p.name()))
        .fold(0, |m, (i, _)| m | 1 << i)
}

/// The enabled plug-ins, in registry order.
pub fn enabled<R: Real>(enabled: &[String]) -> Vec<&'static dyn Plugin<R>> {
    all::<R>()
        .into_iter()
        .filter(|p| enabled.iter().any(|e| e == p.name()))
        .collect()
}

/// Where each plug-in's state and columns sit in the kernel's per-lane and
/// per-row buffers: every registered one has its fixed place (the kernel
/// is compiled once for all of them), so strides are totals over the
/// registry.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Offsets {
    /// (state offset, column offset) per registered plug-in
    pub each: Vec<(usize, usize)>,
    /// reals per lane and per row (at least 1: a buffer is never empty)
    pub state: usize,
    pub columns: usize,
}

pub fn offsets() -> Offsets {
    let mut each = vec![];
    let (mut s, mut c) = (0, 0);
    for p in all::<f64>() {
        each.push((s, c));
        s += p.state_len();
        c += p.columns().len();
    }
    Offsets {
        each,
        state: s.max(1),
        columns: c.max(1),
    }
}

/// The CPU twin's plug-ins of one lane: each enabled one with its state.
pub struct Running<R: Real> {
    on: Vec<(&'static dyn Plugin<R>, Vec<R>)>,
}

impl<R: Real> Running<R> {
    pub fn new(enabled_names: &[String]) -> Self {
        Running {
            on: enabled::<R>(enabled_names)
                .into_iter()
                .map(|p| (p, vec![R::zero(); p.state_len()]))
                .collect(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.on.is_empty()
    }

    /// A sample of the averaging window: the first resets every state.
    pub fn add(&mut self, x: &Seen<R>) {
        for (p, s) in &mut self.on {
            if x.index == 1 {
                p.reset(s);
            }
            p.add(s, x);
        }
    }

    /// The window's columns, the enabled plug-ins' in registry order.
    pub fn finish(&self, n: u32) -> Vec<R> {
        let mut out = vec![];
        for (p, s) in &self.on {
            let mut o = vec![R::zero(); p.columns().len()];
            p.finish(s, n, &mut o);
            out.extend(o);
        }
        out
    }
}
