//! The host's `#[repr(C)]` buffer elements and the kernel's WGSL structs must
//! agree byte for byte, in both precisions: a field out of place makes the GPU
//! read garbage without any error. naga parses the very source the runner
//! compiles (`shader::source::<R>(stepping, counted)`) and lays its structs out by the WGSL
//! rules; each struct is compared with the Rust side by field name, offset,
//! size and alignment, and so is the stride of every runtime-sized array the
//! kernel binds. The module is validated too, so a shader that no longer
//! compiles fails here with naga's message rather than at pipeline creation.

use gearlube_gpu::gpu::layout::{CrossingProbe, GpuState, OrderSample, Probe, RunUniform};
use gearlube_gpu::gpu::shader;
use gearlube_gpu::model::physics::Forces;
use gearlube_gpu::model::{Params, Real, Speed};
use gearlube_gpu::observe::moments::{Acc, Metrics};
use gearlube_gpu::observe::orders::OrderAcc;
use gearlube_gpu::stepping::Stepping;
use naga::{Module, Type, TypeInner};
use std::mem::{align_of, offset_of, size_of};

/// What the Rust side says about one struct: size, alignment, and each
/// field's (WGSL name, offset, size in bytes).
struct RustLayout {
    rust_name: String,
    wgsl_name: &'static str,
    size: usize,
    align: usize,
    fields: Vec<(String, usize, usize)>,
}

/// `rust_layout!(Type<R>, "WgslName", field, field, ...)`: offsets by
/// `offset_of!`, field sizes by `size_of_val` on a default value.
macro_rules! rust_layout {
    ($t:ty, $wgsl:literal, $($f:ident),+ $(,)?) => {{
        let v = <$t>::default();
        RustLayout {
            rust_name: std::any::type_name::<$t>().to_string(),
            wgsl_name: $wgsl,
            size: size_of::<$t>(),
            align: align_of::<$t>(),
            fields: vec![$((stringify!($f).to_string(), offset_of!($t, $f), std::mem::size_of_val(&v.$f))),+],
        }
    }};
}

fn rust_layouts<R: Real>() -> Vec<RustLayout> {
    let mut v = vec![
        rust_layout!(
            Params<R>,
            "Params",
            inv_me,
            rp_over_ip,
            rg_over_ig,
            f_static,
            r_p,
            b,
            delta_s,
            k_pair,
            c_damp,
            p_b,
            s_p,
            rho_p0,
            rho_g0,
            gear_ratio,
            eta,
            w,
            a,
            h_min,
            mu,
            diverge_bound,
            flags,
            zone_u,
            speed_first,
            speed_count,
            out_first,
            _pad,
        ),
        rust_layout!(
            Speed<R>,
            "Speed",
            omega_p,
            h,
            h_unit,
            inc_sub,
            inc_rem,
            inc_frac,
            inc_whole,
            n_seg,
            seg_start,
            seg_steps,
            seg_regime,
            _pad
        ),
        rust_layout!(
            Acc<R>,
            "Acc",
            tot_e,
            tot_e2,
            tot_d2,
            blk_e,
            blk_e2,
            blk_d2,
            e_prev,
            e_ref,
            min_e,
            max_e,
            min_film,
            max_fen,
            max_fhn,
            max_torque,
            n_sep,
            n_back,
        ),
        rust_layout!(
            Metrics<R>,
            "Metrics",
            rdte,
            odte,
            dte_mean,
            dte_std,
            dte_min,
            dte_max,
            separated_fraction,
            back_contact_fraction,
            min_film,
            max_fen,
            max_fhn,
            max_torque,
            status,
            diverged_sample,
        ),
        rust_layout!(
            Forces<R>,
            "Forces",
            f_en,
            f_hn_squeeze,
            f_hn_entrain,
            f_hn,
            f_friction,
            t_fp,
            t_fg,
            f_n,
            t_mp,
            accel,
            contact,
            pairs,
        ),
        rust_layout!(
            GpuState<R>,
            "State",
            e,
            v,
            a,
            sh_e,
            sh_v,
            sh_a,
            sh_sum,
            mk_e,
            mk_v,
            mk_sh_e,
            mk_sh_v,
            tau,
            tgt_tau,
            sh_tau,
            sh_tgt_tau,
            acc,
            psi,
            psi_frac,
            cycles,
            s_psi,
            s_cycles,
            pc_k,
            pc_u0,
            pc_end,
            pc_n,
            pc_inc,
            pc_j,
            planned,
            sec_count,
            sample,
            speed_k,
            lane,
            sh_on,
            region,
            q,
            tgt,
            next,
            n,
            sh_region,
            sh_q,
            sh_tgt,
            sh_next,
            sh_n,
            _pad
        ),
        rust_layout!(Probe<R>, "Probe", e, v, omega_p, psi, instance),
        rust_layout!(OrderAcc<R>, "OrderAcc", tot, blk),
        rust_layout!(OrderSample<R>, "OrderSample", s, psi, cycles),
        rust_layout!(
            CrossingProbe<R>,
            "CrossingProbe",
            e0,
            v0,
            e1,
            v1,
            h,
            region,
            instance
        ),
    ];
    let run = rust_layout!(
        RunUniform,
        "Run",
        n_discard,
        n_average,
        substeps,
        chunk,
        n_instances,
        n_points,
        d0_bits,
        budget,
        sample_cost,
        _p0,
        _p1,
        _p2
    );
    v.push(run);
    v
}

fn parse_src<R: Real>(src: &str) -> Module {
    match naga::front::wgsl::parse_str(src) {
        Ok(m) => m,
        Err(e) => panic!(
            "the {} kernel does not parse:\n{}",
            R::WGSL,
            e.emit_to_string(src)
        ),
    }
}

fn parse<R: Real>() -> Module {
    parse_src::<R>(&shader::source::<R>(Stepping::MeshLocked, false))
}

fn find_struct<'a>(module: &'a Module, name: &str) -> (naga::Handle<Type>, &'a Type) {
    let mut hits = module.types.iter().filter(|(_, t)| {
        t.name.as_deref() == Some(name) && matches!(t.inner, TypeInner::Struct { .. })
    });
    let hit = hits
        .next()
        .unwrap_or_else(|| panic!("no struct {name} in the WGSL module"));
    assert!(
        hits.next().is_none(),
        "two structs named {name} in the WGSL module"
    );
    hit
}

/// Every disagreement between the Rust structs and the WGSL ones in `module`.
fn layout_errors<R: Real>(module: &Module) -> Vec<String> {
    let mut layouter = naga::proc::Layouter::default();
    layouter
        .update(module.to_ctx())
        .expect("naga lays out every type");
    let mut errors = Vec::new();
    for r in rust_layouts::<R>() {
        let (handle, ty) = find_struct(module, r.wgsl_name);
        let TypeInner::Struct { members, span } = &ty.inner else {
            unreachable!()
        };
        let wgsl: Vec<(String, usize, usize)> = members
            .iter()
            .map(|m| {
                (
                    m.name.clone().unwrap_or_default(),
                    m.offset as usize,
                    layouter[m.ty].size as usize,
                )
            })
            .collect();
        if wgsl != r.fields {
            errors.push(format!(
                "{} vs WGSL {} ({}): fields differ\n  Rust (name, offset, size): {:?}\n  WGSL (name, offset, size): {:?}",
                r.rust_name, r.wgsl_name, R::WGSL, r.fields, wgsl
            ));
        }
        if *span as usize != r.size || layouter[handle].size as usize != r.size {
            errors.push(format!(
                "{} is {} bytes, WGSL {} spans {} ({})",
                r.rust_name,
                r.size,
                r.wgsl_name,
                span,
                R::WGSL
            ));
        }
        // round_up(1) of a power-of-two alignment is the alignment itself
        let wgsl_align = layouter[handle].alignment.round_up(1) as usize;
        if wgsl_align != r.align {
            errors.push(format!(
                "{} is aligned to {}, WGSL {} to {} ({})",
                r.rust_name,
                r.align,
                r.wgsl_name,
                wgsl_align,
                R::WGSL
            ));
        }
        println!(
            "{:>6} {:<8} {:>4} bytes, {} fields agree",
            R::WGSL,
            r.wgsl_name,
            r.size,
            r.fields.len()
        );
    }

    // The host uploads slices of these structs: the stride of each runtime
    // array the kernel binds must be the Rust element size.
    let expect: [(&str, usize); 9] = [
        ("Params", size_of::<Params<R>>()),
        ("Speed", size_of::<Speed<R>>()),
        ("State", size_of::<GpuState<R>>()),
        ("Metrics", size_of::<Metrics<R>>()),
        ("Probe", size_of::<Probe<R>>()),
        ("Forces", size_of::<Forces<R>>()),
        ("OrderAcc", size_of::<OrderAcc<R>>()),
        ("OrderSample", size_of::<OrderSample<R>>()),
        ("CrossingProbe", size_of::<CrossingProbe<R>>()),
    ];
    for (name, size) in expect {
        let (h, _) = find_struct(module, name);
        let strides: Vec<u32> = module
            .types
            .iter()
            .filter_map(|(_, t)| match t.inner {
                TypeInner::Array {
                    base,
                    size: naga::ArraySize::Dynamic,
                    stride,
                } if base == h => Some(stride),
                _ => None,
            })
            .collect();
        if strides.is_empty() {
            errors.push(format!(
                "no runtime-sized array of {name} in the WGSL module ({})",
                R::WGSL
            ));
        }
        for s in strides {
            if s as usize != size {
                errors.push(format!(
                    "array<{name}> has stride {s}, Rust element size is {size} ({})",
                    R::WGSL
                ));
            }
        }
    }
    errors
}

fn check_layouts<R: Real>() {
    let errors = layout_errors::<R>(&parse::<R>());
    assert!(
        errors.is_empty(),
        "layout mismatches:\n{}",
        errors.join("\n")
    );
}

/// Both modules, one per stepping (`shader::stepping_glue`), each as the
/// chunked budget compiles it and as the counted one does (subgroup
/// operations, the refinement as a loop: `shader::group_glue`); the
/// counted one must need the subgroup capability, or its count would not
/// be the group's.
fn validate<R: Real>() {
    use naga::valid::{
        Capabilities, ShaderStages, SubgroupOperationSet, ValidationFlags, Validator,
    };
    let caps = if R::WGSL == "f64" {
        Capabilities::FLOAT64
    } else {
        Capabilities::empty()
    };
    for stepping in [Stepping::SampleLocked, Stepping::MeshLocked] {
        for counted in [false, true] {
            let src = shader::source::<R>(stepping, counted);
            let module = parse_src::<R>(&src);
            let mut v = Validator::new(
                ValidationFlags::all(),
                caps | if counted {
                    Capabilities::SUBGROUP
                } else {
                    Capabilities::empty()
                },
            );
            v.subgroup_stages(ShaderStages::COMPUTE)
                .subgroup_operations(SubgroupOperationSet::all());
            if let Err(e) = v.validate(&module) {
                panic!(
                    "the {} {} kernel (counted: {counted}) fails naga validation:\n{}",
                    R::WGSL,
                    stepping.name(),
                    e.emit_to_string(&src)
                );
            }
            if counted {
                let r = Validator::new(ValidationFlags::all(), caps).validate(&module);
                assert!(
                    r.is_err(),
                    "the counted {} {} kernel validated without Capabilities::SUBGROUP",
                    R::WGSL,
                    stepping.name()
                );
            }
        }
    }
}

#[test]
fn buffer_structs_match_wgsl_f32() {
    check_layouts::<f32>();
}

#[test]
fn buffer_structs_match_wgsl_f64() {
    check_layouts::<f64>();
}

#[test]
fn kernel_validates_f32() {
    validate::<f32>();
}

#[test]
fn kernel_validates_f64() {
    validate::<f64>();
}

/// The f32 kernel must not need SHADER_F64: validating it without the
/// capability is done above; here the f64 kernel must *need* it, or the
/// `real` alias is not reaching the code (and the f64 path would silently be
/// an f32 one).
#[test]
fn f64_kernel_needs_float64() {
    let module = parse::<f64>();
    let r = naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::empty(),
    )
    .validate(&module);
    assert!(
        r.is_err(),
        "the f64 kernel validated without Capabilities::FLOAT64"
    );
}

/// The comparison has teeth: the kernel source with two Params fields
/// swapped, or with Params' trailing padding dropped, or with a Probe real
/// moved behind a u32 (which inserts padding in f64), must be reported.
#[test]
fn layout_check_catches_mismatches() {
    fn mutated<R: Real>(from: &str, to: &str) -> Vec<String> {
        let src = shader::source::<R>(Stepping::MeshLocked, false);
        assert!(
            src.contains(from),
            "mutation target {from:?} is no longer in the kernel source; update this test"
        );
        layout_errors::<R>(&parse_src::<R>(&src.replacen(from, to, 1)))
    }
    let swapped = "    rg_over_ig: real,\n    rp_over_ip: real,\n";
    let orig = "    rp_over_ip: real,\n    rg_over_ig: real,\n";
    let e = mutated::<f32>(orig, swapped);
    assert!(
        e.iter()
            .any(|m| m.contains("Params") && m.contains("fields differ")),
        "swap not caught: {e:?}"
    );
    let e = mutated::<f64>(
        "    out_first: u32,\n    _pad: u32,\n",
        "    out_first: u32,\n",
    );
    assert!(
        e.iter()
            .any(|m| m.contains("Params") && m.contains("fields differ")),
        "missing _pad not caught: {e:?}"
    );
    let e = mutated::<f32>(
        "    out_first: u32,\n    _pad: u32,\n",
        "    out_first: u32,\n",
    );
    assert!(
        e.iter()
            .any(|m| m.contains("Params") && m.contains("bytes")),
        "f32 size change not caught: {e:?}"
    );
    let e = mutated::<f64>(
        "    omega_p: real,\n    psi: u32,\n    instance: u32,\n",
        "    psi: u32,\n    omega_p: real,\n    instance: u32,\n",
    );
    assert!(
        e.iter().any(|m| m.contains("Probe")),
        "Probe reorder not caught: {e:?}"
    );
}

/// The Φ polynomial's coefficients are written out twice, in
/// src/model/physics.rs and in shaders/physics.wgsl: every `real(<literal>)`
/// of the WGSL `film_phi_poly`, in order, must be the Rust constant (f64
/// branch first, then f32), digit for digit as f64.
#[test]
fn phi_coefficients_match_wgsl() {
    use gearlube_gpu::model::physics::{PHI_F32, PHI_F64};
    let src = shader::FILES[0].1;
    assert_eq!(shader::FILES[0].0, "physics.wgsl");
    let start = src.find("fn film_phi_poly").expect("film_phi_poly in WGSL");
    let body = &src[start..start + src[start..].find("\n}\n").expect("end of fn")];
    let lits: Vec<f64> = body
        .split("real(")
        .skip(1)
        .map(|s| s[..s.find(')').unwrap()].trim().parse::<f64>().unwrap())
        .collect();
    let want: Vec<f64> = PHI_F64.iter().chain(PHI_F32.iter()).copied().collect();
    assert_eq!(lits, want, "WGSL and Rust Φ coefficients differ");
}

/// The constants the twins share are written into the kernel's header from
/// the Rust side, and nowhere else: each must be in the parsed module with
/// its Rust value, and no WGSL file may define one again (a copy would
/// drift).
#[test]
fn shared_constants_come_from_rust() {
    let module = parse::<f32>();
    for (name, value) in shader::shared_constants() {
        let (_, c) = module
            .constants
            .iter()
            .find(|(_, c)| c.name.as_deref() == Some(name))
            .unwrap_or_else(|| panic!("{name} is not a constant of the kernel"));
        let got = match module.global_expressions[c.init] {
            naga::Expression::Literal(naga::Literal::U32(x)) => x,
            ref other => panic!("{name}: {other:?}"),
        };
        assert_eq!(got, value, "{name}");
        for (file, text) in shader::FILES {
            assert!(
                !text.contains(&format!("const {name}")),
                "shaders/{file} defines {name} again; it comes from the header"
            );
        }
    }
    // and the phase scale is 2^-32 exactly
    assert!(shader::header::<f32>().contains("const PHASE_SCALE: real = 2.3283064365386963e-10;"));
    assert_eq!(2.3283064365386963e-10f64, 1.0 / 4294967296.0);
}
