//! The kernel's floating-point work, counted in naga's IR of the WGSL the
//! GPU compiles (the same module, header and precision included).
//!
//! Method: every float `+ - * /` counts 1 per component (a vec2 add is 2),
//! `fma` 2, and the other float built-ins (`abs`, `min`, `max`, `sqrt`,
//! `floor`, `log`, …) 1; negation, comparisons, selects, conversions and
//! integer work count 0. A call adds its callee's count. Where the code
//! branches (`if`, `switch`) both the cheaper and the dearer side are
//! followed, so a count is a range [min, max]: the max is what a GPU's
//! SIMD group executes when its lanes take different sides (and what a
//! software driver executes always), the min the cheapest lane alone.
//! Loops are not unrolled: the functions counted have none (checked).

use anyhow::{Context, Result, bail};
use naga::{Expression, Handle, MathFunction, Module, ScalarKind, Statement, TypeInner};
use std::collections::HashMap;

/// Floating-point operations, cheapest and dearest path.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct Flops {
    pub min: u64,
    pub max: u64,
}

impl std::ops::Add for Flops {
    type Output = Flops;
    fn add(self, o: Flops) -> Flops {
        Flops {
            min: self.min + o.min,
            max: self.max + o.max,
        }
    }
}

impl std::ops::Mul<u64> for Flops {
    type Output = Flops;
    fn mul(self, k: u64) -> Flops {
        Flops {
            min: self.min * k,
            max: self.max * k,
        }
    }
}

pub struct Counter {
    module: Module,
    info: naga::valid::ModuleInfo,
    memo: HashMap<Handle<naga::Function>, Flops>,
}

impl Counter {
    /// Parses and validates WGSL (the kernel's full source).
    pub fn new(source: &str) -> Result<Self> {
        let module = naga::front::wgsl::parse_str(source)
            .map_err(|e| anyhow::anyhow!("WGSL: {}", e.emit_to_string(source)))?;
        let info = naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::all(),
        )
        .validate(&module)
        .map_err(|e| anyhow::anyhow!("WGSL validation: {e:?}"))?;
        Ok(Counter {
            module,
            info,
            memo: HashMap::new(),
        })
    }

    /// The count of the named function, its callees included.
    pub fn function(&mut self, name: &str) -> Result<Flops> {
        let h = self
            .module
            .functions
            .iter()
            .find(|(_, f)| f.name.as_deref() == Some(name))
            .map(|(h, _)| h)
            .with_context(|| format!("no function {name} in the kernel"))?;
        self.count_fn(h)
    }

    /// The function's own operations, calls counted as 0 (for checking
    /// against a count by hand).
    pub fn own(&mut self, name: &str) -> Result<Flops> {
        let (h, f) = self
            .module
            .functions
            .iter()
            .find(|(_, f)| f.name.as_deref() == Some(name))
            .with_context(|| format!("no function {name} in the kernel"))?;
        let f = f.clone();
        self.block(h, &f, &f.body, false)
    }

    fn count_fn(&mut self, h: Handle<naga::Function>) -> Result<Flops> {
        if let Some(c) = self.memo.get(&h) {
            return Ok(*c);
        }
        let f = self.module.functions[h].clone();
        let c = self.block(h, &f, &f.body, true)?;
        self.memo.insert(h, c);
        Ok(c)
    }

    fn block(
        &mut self,
        h: Handle<naga::Function>,
        f: &naga::Function,
        b: &naga::Block,
        calls: bool,
    ) -> Result<Flops> {
        let mut c = Flops::default();
        for s in b.iter() {
            c = c + match s {
                Statement::Emit(range) => {
                    let mut e = 0;
                    for x in range.clone() {
                        e += self.expression(h, f, x);
                    }
                    Flops { min: e, max: e }
                }
                Statement::Block(inner) => self.block(h, f, inner, calls)?,
                Statement::If { accept, reject, .. } => {
                    let (a, r) = (
                        self.block(h, f, accept, calls)?,
                        self.block(h, f, reject, calls)?,
                    );
                    Flops {
                        min: a.min.min(r.min),
                        max: a.max.max(r.max),
                    }
                }
                Statement::Switch { cases, .. } => {
                    let mut lo = u64::MAX;
                    let mut hi = 0;
                    for case in cases {
                        let k = self.block(h, f, &case.body, calls)?;
                        lo = lo.min(k.min);
                        hi = hi.max(k.max);
                    }
                    Flops {
                        min: if lo == u64::MAX { 0 } else { lo },
                        max: hi,
                    }
                }
                Statement::Loop { .. } => bail!(
                    "{} has a loop: its count would depend on the trip count",
                    f.name.as_deref().unwrap_or("?")
                ),
                Statement::Call { function, .. } if calls => self.count_fn(*function)?,
                _ => Flops::default(),
            };
        }
        Ok(c)
    }

    /// Components of a float-typed expression, 0 for anything else.
    fn float_width(&self, h: Handle<naga::Function>, x: Handle<Expression>) -> u64 {
        match self.info[h][x].ty.inner_with(&self.module.types) {
            TypeInner::Scalar(s) if s.kind == ScalarKind::Float => 1,
            TypeInner::Vector { size, scalar } if scalar.kind == ScalarKind::Float => *size as u64,
            _ => 0,
        }
    }

    fn expression(
        &self,
        h: Handle<naga::Function>,
        f: &naga::Function,
        x: Handle<Expression>,
    ) -> u64 {
        use naga::BinaryOperator as B;
        match &f.expressions[x] {
            Expression::Binary {
                op: B::Add | B::Subtract | B::Multiply | B::Divide,
                ..
            } => self.float_width(h, x),
            Expression::Math { fun, .. } => {
                let w = self.float_width(h, x);
                match fun {
                    MathFunction::Fma => 2 * w,
                    // built-ins that return a float per component
                    _ => w,
                }
            }
            _ => 0,
        }
    }
}

/// One RK4 step of the kernel, a leg of `stepping::events`: its three
/// stages with their right-hand sides (`rk4_leg`), the two meshes it
/// evaluates, the forces at the new state (the next step's first stage)
/// and, with contact events located, the search for a crossing on its
/// Hermite (a step without a crossing is one leg; one with a crossing
/// three).
pub fn rk4_step<R: crate::model::Real>(located: bool) -> Result<Flops> {
    let mut c = Counter::new(&super::shader::source::<R>(
        crate::stepping::Stepping::MeshLocked,
        false,
    ))?;
    let search = if located {
        c.function("crossing")?
    } else {
        Flops::default()
    };
    Ok(c.function("rk4_leg")?
        + (c.function("phase_real")? + c.function("mesh_at")?) * 2
        + c.function("forces_region")?
        + search)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The counter against counts by hand of two functions of the kernel
    /// (written out in the comments), so a miscount of operators, vector
    /// widths or calls shows.
    #[test]
    fn counts_by_hand_agree() {
        let mut c = Counter::new(&crate::gpu::shader::source::<f32>(
            crate::stepping::Stepping::MeshLocked,
            false,
        ))
        .unwrap();
        // rk4_leg, its own work: half = 0.5h, sixth = h/6 (2); the three
        // stage arguments e0 + half k.x, v0 + half k.y (2 x 2 each: 12);
        // e0 + sixth (k1 + 2 k2 + 2 k3 + k4), and for v (7 each: 14) = 28
        assert_eq!(c.own("rk4_leg").unwrap(), Flops { min: 28, max: 28 });
        // hermite: t2, t3 (2); h00 4, h10 3, h01 3, h11 1 (11); d00 3, d10
        // 4, d11 3 (10); the value: 6 products, 3 sums (9); the rate:
        // e0 - e1, d00 times it, / h, two products, two sums (7): 39
        assert_eq!(c.function("hermite").unwrap(), Flops { min: 39, max: 39 });
        // a call adds the callee: rk4_leg = own + 3 right-hand sides
        let rhs = c.function("forces_region").unwrap();
        assert_eq!(
            c.function("rk4_leg").unwrap(),
            Flops { min: 28, max: 28 } + rhs * 3
        );
        // branches make a range, the step is dearer than its stages
        assert!(rhs.min < rhs.max, "{rhs:?}");
        let step = rk4_step::<f32>(false).unwrap();
        assert!(step.max > c.function("rk4_leg").unwrap().max);
        // the crossing search adds to a located leg
        let located = rk4_step::<f32>(true).unwrap();
        assert!(located.min > step.min, "{located:?} {step:?}");
        // f64 uses the wider film polynomial: more work, not less
        let step64 = rk4_step::<f64>(false).unwrap();
        assert!(step64.max >= step.max, "{step64:?} {step:?}");
        eprintln!("one RK4 step: f32 {step:?} ({located:?} located), f64 {step64:?}; rhs {rhs:?}");
    }
}
