//! Instance, adapter and device (wgpu 30).

use crate::knobs::Knobs;
use anyhow::{Context as _, Result, anyhow, bail};

/// One adapter as `gearlube-gpu devices` lists it.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AdapterDesc {
    pub name: String,
    pub backend: String,
    pub device_type: String,
    pub driver: String,
    pub shader_f64: bool,
}

/// The adapter cannot run f64: a config error (`[simulation] precision`),
/// which the CLI reports with exit status 2.
#[derive(Debug)]
pub struct NoShaderF64(pub String);

impl std::fmt::Display for NoShaderF64 {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for NoShaderF64 {}

pub struct Gpu {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub desc: AdapterDesc,
    pub limits: wgpu::Limits,
    /// invocations per workgroup of the integrate kernel (`workgroup_for`)
    pub workgroup: u32,
    /// chunks past the loop budget let through (`Knobs::unsafe_chunk`)
    pub unsafe_chunk: bool,
    /// the device runs subgroup operations, so the kernel counts its SIMD
    /// group's loop iterations and a located leg's refinement is a loop
    /// (`runner::Budget::Counted`, `shader::group_glue`); off with
    /// `Knobs::chunked` (GEARLUBE_CHUNKED=1), or where the adapter has none
    pub subgroups: bool,
    /// the loop iterations a counted dispatch may take: `shader::LOOP_BUDGET`
    /// (a test raises it past the cap to see the driver cut the dispatch)
    pub loop_budget: u32,
}

/// The integrate kernel's workgroup size on this adapter, a pipeline
/// override: `asked` (GEARLUBE_WORKGROUP, `Knobs::workgroup`) when given (a
/// power of two, 1-256), else 64.
/// Measured on lavapipe (a software adapter: 8-wide SIMD on each core, a
/// workgroup is one job for one core) 32 to 256 run within the machine's
/// noise of 64 (README, Speed), so 64 for both kinds: it is two NVIDIA
/// warps or one AMD wavefront, the smallest size that fills a SIMD unit on
/// both, and a kernel this register-heavy gains nothing from more
/// invocations a group (none share memory). A card's `bench` with
/// GEARLUBE_WORKGROUP=32/128/256 is how to check it there.
pub fn workgroup_for(_desc: &AdapterDesc, asked: Option<&str>) -> Result<u32> {
    match asked {
        Some(v) => match v.parse::<u32>() {
            Ok(n) if n.is_power_of_two() && n <= 256 => Ok(n),
            _ => anyhow::bail!("GEARLUBE_WORKGROUP={v}: a power of two from 1 to 256"),
        },
        None => Ok(64),
    }
}

fn instance() -> wgpu::Instance {
    let mut d = wgpu::InstanceDescriptor::new_without_display_handle();
    d.backends = wgpu::Backends::all().with_env();
    d.flags = wgpu::InstanceFlags::from_build_config().with_env();
    // debug builds ask for the Khronos validation layer, which is usually not
    // installed and only adds noise (and time) here
    d.flags.remove(wgpu::InstanceFlags::VALIDATION);
    wgpu::Instance::new(d)
}

fn describe(a: &wgpu::Adapter) -> AdapterDesc {
    let i = a.get_info();
    AdapterDesc {
        name: i.name,
        backend: format!("{:?}", i.backend),
        device_type: format!("{:?}", i.device_type),
        driver: format!("{} {}", i.driver, i.driver_info).trim().to_string(),
        shader_f64: a.features().contains(wgpu::Features::SHADER_F64),
    }
}

/// A real GPU first, software adapters last; among equals, f64 support.
fn rank(d: &AdapterDesc) -> (u8, bool) {
    let t = match d.device_type.as_str() {
        "DiscreteGpu" => 0,
        "IntegratedGpu" => 1,
        "VirtualGpu" => 2,
        "Cpu" => 3,
        _ => 4,
    };
    (t, !d.shader_f64)
}

fn adapters() -> Vec<wgpu::Adapter> {
    let inst = instance();
    pollster::block_on(inst.enumerate_adapters(wgpu::Backends::all().with_env()))
        .into_iter()
        .filter(|a| {
            a.get_downlevel_capabilities()
                .flags
                .contains(wgpu::DownlevelFlags::COMPUTE_SHADERS)
        })
        .collect()
}

pub fn list() -> Vec<AdapterDesc> {
    let mut v: Vec<AdapterDesc> = adapters().iter().map(describe).collect();
    v.sort_by_key(rank);
    v
}

/// Set a private XDG_RUNTIME_DIR when none is set: without it the Vulkan
/// loader prints two harmless but alarming error lines. It changes the
/// process's environment, so the program calls it at start-up, before any
/// thread (the CLI, the tests' set-up); the library never does.
pub fn quiet_loader() {
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        let dir = std::env::temp_dir().join(format!("gearlube-xdg-{}", std::process::id()));
        if std::fs::create_dir_all(&dir).is_ok() {
            #[cfg(unix)]
            {
                use std::os::unix::fs::PermissionsExt;
                let _ = std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o700));
            }
            // SAFETY: called before any thread that reads the environment is
            // started (CLI start-up, test set-up).
            unsafe { std::env::set_var("XDG_RUNTIME_DIR", &dir) };
        }
    }
}

impl Gpu {
    /// Opens the best adapter, or the first whose name contains `name`
    /// (case-insensitive). `need_f64` asks for SHADER_F64. The default
    /// knobs: workgroup 64, the loop budget kept.
    pub fn open(name: Option<&str>, need_f64: bool) -> Result<Gpu> {
        Gpu::open_with(name, need_f64, &Knobs::default())
    }

    /// `open` with the workgroup size and the chunk guard of `knobs`.
    pub fn open_with(name: Option<&str>, need_f64: bool, knobs: &Knobs) -> Result<Gpu> {
        let mut all: Vec<(AdapterDesc, wgpu::Adapter)> =
            adapters().into_iter().map(|a| (describe(&a), a)).collect();
        if all.is_empty() {
            bail!(
                "no GPU adapter found (no Vulkan, GL, Metal or DX12 driver offers compute); install a driver, e.g. `apt-get install mesa-vulkan-drivers libvulkan1` for the software adapter, or use --backend cpu"
            );
        }
        all.sort_by_key(|(d, _)| rank(d));
        let (desc, adapter) = match name {
            Some(n) => {
                let n_l = n.to_lowercase();
                let names: Vec<String> = all
                    .iter()
                    .map(|(d, _)| format!("{} ({})", d.name, d.backend))
                    .collect();
                all.into_iter()
                    .find(|(d, _)| {
                        d.name.to_lowercase().contains(&n_l) || d.backend.to_lowercase() == n_l
                    })
                    .ok_or_else(|| {
                        anyhow!(
                            "no adapter matches --adapter {n:?}; available: {}",
                            names.join(", ")
                        )
                    })?
            }
            None => all.into_iter().next().expect("non-empty"),
        };
        if need_f64 && !desc.shader_f64 {
            return Err(anyhow::Error::new(NoShaderF64(format!(
                "\"f64\" needs an adapter with SHADER_F64, and {} ({}) has none; allowed here: \"f32\", or choose another adapter (`gearlube-gpu devices`, --adapter)",
                desc.name, desc.backend
            ))));
        }
        let alimits = adapter.limits();
        let mut limits = wgpu::Limits::downlevel_defaults();
        limits.max_storage_buffer_binding_size = alimits.max_storage_buffer_binding_size;
        limits.max_buffer_size = alimits.max_buffer_size;
        limits.max_storage_buffers_per_shader_stage =
            alimits.max_storage_buffers_per_shader_stage.max(6);
        limits.max_compute_workgroups_per_dimension = alimits.max_compute_workgroups_per_dimension;
        let mut features = if need_f64 {
            wgpu::Features::SHADER_F64
        } else {
            wgpu::Features::empty()
        };
        let subgroups = !knobs.chunked && adapter.features().contains(wgpu::Features::SUBGROUP);
        if subgroups {
            features |= wgpu::Features::SUBGROUP;
        }
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("gearlube"),
            required_features: features,
            required_limits: limits.clone(),
            ..Default::default()
        }))
        .with_context(|| {
            format!(
                "could not open a device on {} ({})",
                desc.name, desc.backend
            )
        })?;
        let workgroup = workgroup_for(&desc, knobs.workgroup.as_deref())?;
        Ok(Gpu {
            device,
            queue,
            desc,
            limits,
            workgroup,
            unsafe_chunk: knobs.unsafe_chunk,
            subgroups,
            loop_budget: super::shader::LOOP_BUDGET as u32,
        })
    }
}
