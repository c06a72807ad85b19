//! Helpers shared by the GPU integration tests.
#![allow(dead_code)]

use gearlube_gpu::gpu::{Gpu, context::quiet_loader};
use gearlube_gpu::model::*;

/// xorshift64*: tiny, seeded, deterministic (no extra crates).
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        let mut x = self.0;
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        self.0 = x;
        x.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    pub fn next_u32(&mut self) -> u32 {
        (self.next_u64() >> 32) as u32
    }
    /// uniform in [0, 1)
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
    pub fn log_uniform(&mut self, lo: f64, hi: f64) -> f64 {
        (lo.ln() + (hi.ln() - lo.ln()) * self.unit()).exp()
    }
    /// uniform in 0..n
    pub fn below(&mut self, n: usize) -> usize {
        (self.unit() * n as f64) as usize
    }
}

/// The GPU, or a panic that says why: these tests fail without one. The test
/// command installs Mesa's lavapipe, which offers SHADER_F64.
pub fn open_gpu(need_f64: bool) -> Gpu {
    quiet_loader();
    match Gpu::open(None, need_f64) {
        Ok(g) => {
            eprintln!("adapter: {:?}", g.desc);
            g
        }
        Err(e) => panic!(
            "GPU tests need an adapter{} and none could be opened: {e:#}\n\
             (install Mesa's software Vulkan driver: apt-get install -y mesa-vulkan-drivers libvulkan1)",
            if need_f64 { " with SHADER_F64" } else { "" }
        ),
    }
}

/// One entry of tests/data/reference_points.json (only what defines the run).
#[derive(Clone, Debug)]
pub struct RefPoint {
    pub model: Model,
    pub profile: ContactProfile,
    pub viscosity: f64,
    pub rpm: f64,
    pub substeps: u32,
}

impl RefPoint {
    pub fn label(&self) -> String {
        format!(
            "{} {:?} eta={} {} rpm ns={}",
            self.model.name(),
            self.profile,
            self.viscosity,
            self.rpm,
            self.substeps
        )
    }
}

pub fn reference_points() -> Vec<RefPoint> {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/reference_points.json"
    );
    let d: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).expect("read reference points"))
            .expect("reference points are JSON");
    d["points"]
        .as_array()
        .expect("points array")
        .iter()
        .map(|p| RefPoint {
            model: Model::parse(p["model"].as_str().unwrap()).expect("known model"),
            profile: match p["contact_profile"].as_str().unwrap() {
                "exact" => ContactProfile::Exact,
                "fourier30" => ContactProfile::Fourier30,
                other => panic!("unknown contact profile {other}"),
            },
            viscosity: p["viscosity"].as_f64().unwrap(),
            rpm: p["speed_rpm"].as_f64().unwrap(),
            substeps: p["substeps"].as_u64().unwrap() as u32,
        })
        .collect()
}

/// Physical description with the paper's reference values and a viscosity.
pub fn physical(viscosity: f64) -> Physical {
    Physical {
        viscosity,
        ..Physical::default()
    }
}

pub fn options(model: Model, profile: ContactProfile) -> Options {
    Options {
        model,
        profile,
        ..Options::default()
    }
}

/// One lane per (physical, options, speeds in rpm): Params with speed_first,
/// speed_count and out_first filled in, and the matching speed table.
pub fn lanes<R: Real>(
    specs: &[(Physical, Options, Vec<f64>)],
    substeps: u32,
) -> (Vec<Params<R>>, Vec<Speed<R>>) {
    let mut params = Vec::new();
    let mut speeds = Vec::new();
    for (phys, opt, rpms) in specs {
        let mut p: Params<R> = Params::new(phys, opt);
        p.speed_first = speeds.len() as u32;
        p.speed_count = rpms.len() as u32;
        p.out_first = speeds.len() as u32;
        for &n in rpms {
            speeds.push(Speed::new(n, phys.teeth_pinion, 1e-5, substeps));
        }
        params.push(p);
    }
    (params, speeds)
}

/// |a - b| / max(|b|, scale): relative error where b is large, absolute
/// error in units of `scale` where b passes near zero.
pub fn rel(a: f64, b: f64, scale: f64) -> f64 {
    if a == b {
        0.0
    } else {
        (a - b).abs() / b.abs().max(scale)
    }
}

/// The lanes through the kernel directly (one batch, a given chunk, 2
/// substeps; chunk 0: the largest under the loop cap).
pub fn gpu_batch<R: Real>(
    gpu: &Gpu,
    lanes: &[gearlube_gpu::schedule::Lane],
    s: &gearlube_gpu::config::Simulation,
    chunk: u32,
) -> gearlube_gpu::gpu::BatchOut<R> {
    let kernel = gearlube_gpu::gpu::Kernel::<R>::new(gpu).expect("kernel");
    let refs: Vec<&gearlube_gpu::schedule::Lane> = lanes.iter().collect();
    let ns = 2;
    let (params, speeds, rows) = gearlube_gpu::engine::layout::<R>(&refs, ns, s);
    let shape = lanes
        .iter()
        .map(|l| gearlube_gpu::engine::loop_shape(l, s, ns))
        .fold(
            gearlube_gpu::gpu::shader::sample_locked(ns),
            gearlube_gpu::engine::worst_shape,
        );
    let start = vec![gearlube_gpu::solver::Start::<R>::default(); lanes.len()];
    let orders = s.diag.orders_m();
    gearlube_gpu::gpu::run_batch(
        gpu,
        &kernel,
        &gearlube_gpu::gpu::Batch {
            params: &params,
            speeds: &speeds,
            rows,
            discard: s.discard,
            average: s.average,
            substeps: ns,
            chunk: if chunk == 0 {
                gearlube_gpu::gpu::shader::max_chunk(shape, s.discard + s.average)
            } else {
                chunk
            },
            shape,
            start: &start,
            ends: false,
            stepping: s.stepping,
            events: s.contact_events,
            points: s.diag.poincare_points,
            orders: &orders,
            lyapunov: s.diag.lyapunov.then(|| {
                gearlube_gpu::observe::lyapunov::offset_bits(s.diag.offset(
                    !R::WIDE,
                    s.contact_events == gearlube_gpu::stepping::ContactEvents::Located,
                ))
            }),
            plugins: gearlube_gpu::observe::plugins::mask(&s.diag.observers),
        },
        &mut |_| {},
        &|| false,
    )
    .expect("GPU run")
}

/// The binary under test, with the runtime dir that scripts/test.sh sets
/// (it keeps the Vulkan loader quiet) and none of the developer knobs a test
/// did not ask for (a test sets them after this).
pub fn bin() -> std::process::Command {
    let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_gearlube-gpu"));
    test_env(&mut c);
    c
}

/// What `bin` sets, for a command that runs the binary through another
/// (a shell that execs it).
pub fn test_env(c: &mut std::process::Command) {
    quiet_loader();
    c.env(
        "XDG_RUNTIME_DIR",
        std::env::var_os("XDG_RUNTIME_DIR").unwrap(),
    );
    c.env_remove("GEARLUBE_UNSAFE_CHUNK");
    c.env_remove("GEARLUBE_CHECK_SKEW");
    // under CI a missing adapter fails a test whatever runs it (scripts/
    // test.sh sets this too; `CI=true cargo test` alone must not let
    // `--backend auto` fall back to the CPU and pass)
    if gpu_required() {
        c.env("GEARLUBE_REQUIRE_GPU", "1");
    }
}

/// Whether this run must have the GPU and all it offers (CI=true, or
/// GEARLUBE_REQUIRE_GPU=1): a missing adapter or feature fails, never skips.
pub fn gpu_required() -> bool {
    std::env::var("CI").as_deref() == Ok("true")
        || std::env::var("GEARLUBE_REQUIRE_GPU").as_deref() == Ok("1")
}

/// Writes `text` to `dir/name` and returns the path.
pub fn write(dir: &std::path::Path, name: &str, text: &str) -> std::path::PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// Runs a command that must succeed; its stderr.
pub fn ok(c: &mut std::process::Command) -> String {
    let o = c.output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stderr).to_string()
}

/// A CSV's header and records.
pub fn records(path: &std::path::Path) -> (Vec<String>, Vec<csv::StringRecord>) {
    let mut r = csv::Reader::from_path(path).unwrap();
    let h = r.headers().unwrap().iter().map(String::from).collect();
    (h, r.records().map(|x| x.unwrap()).collect())
}

/// An interrupted run resumed (`interrupt_and_resume`).
pub struct Resumed {
    /// the run never interrupted, and the interrupted-then-resumed one
    pub full: std::path::PathBuf,
    pub part: std::path::PathBuf,
    /// lanes the checkpoint held when the run stopped, of `lanes`
    pub kept: usize,
    /// instance-steps of the whole run and of the resumed one (manifests)
    pub whole_steps: u64,
    pub resumed_steps: u64,
}

/// The kill-and-resume harness of the CLI tests: runs `command config`
/// (CPU, `--block block`) whole to `full.csv`; runs it again to `part.csv`,
/// sends `signal` once the checkpoint holds `block` lanes, hands the
/// stopped run's output and the lanes kept to `stopped` (what must hold
/// before the resume), then resumes it with `--resume`. The CSVs and the
/// steps redone are the caller's to compare.
pub fn interrupt_and_resume(
    dir: &std::path::Path,
    command: &str,
    config: &std::path::Path,
    block: usize,
    signal: &str,
    stopped: impl FnOnce(&std::process::Output, usize),
) -> Resumed {
    use std::time::{Duration, Instant};
    let args = |out: &std::path::Path| {
        let mut c = bin();
        c.arg(command).arg(config).arg("-o").arg(out).args([
            "--backend",
            "cpu",
            "--block",
            &block.to_string(),
        ]);
        c
    };
    let full = dir.join("full.csv");
    ok(&mut args(&full));
    let part = dir.join("part.csv");
    let ck = dir.join("part.checkpoint");
    let child = args(&part)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while std::fs::read_to_string(&ck)
        .map(|t| t.lines().count())
        .unwrap_or(0)
        < 1 + block
    {
        assert!(t0.elapsed() < Duration::from_secs(120), "no progress");
        std::thread::sleep(Duration::from_millis(10));
    }
    let st = std::process::Command::new("kill")
        .args([&format!("-{signal}"), &child.id().to_string()])
        .status()
        .unwrap();
    assert!(st.success());
    let o = child.wait_with_output().unwrap();
    let kept = std::fs::read_to_string(&ck).unwrap().lines().count() - 1;
    stopped(&o, kept);
    ok(args(&part).arg("--resume"));
    let steps = |name: &str| -> u64 {
        let m: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join(name)).unwrap()).unwrap();
        m["instance_steps"].as_u64().unwrap()
    };
    Resumed {
        full,
        part,
        kept,
        whole_steps: steps("full.manifest.json"),
        resumed_steps: steps("part.manifest.json"),
    }
}

/// The CPU twin of one lane of a GPU batch: the lane's speeds under `s`'s
/// stepping, contact events, window and diagnostics, `substeps` fixed, from
/// static equilibrium, in R. The twin tests compare the GPU's rows with
/// these points one by one.
pub fn cpu_twin<R: Real>(
    l: &gearlube_gpu::schedule::Lane,
    s: &gearlube_gpu::config::Simulation,
    substeps: u32,
) -> Vec<gearlube_gpu::solver::Point<R>> {
    use gearlube_gpu::solver::{Start, Window, run_lane_observed};
    let p: Params<R> = Params::new(&l.phys, &l.opt);
    let speeds = gearlube_gpu::engine::lane_speeds::<R>(l, s, substeps);
    let mut st = gearlube_gpu::stepping::fixed::<R>(s.stepping, s.contact_events, s.dt, substeps);
    run_lane_observed(
        &p,
        &speeds,
        Window {
            discard: s.discard,
            average: s.average,
        },
        &s.diag,
        st.as_mut(),
        Start::default(),
        None,
    )
    .0
}

/// Impacting points (separated 10–70% of the time): every model, the film
/// both ways (`film_in_contact`): tests/events.rs holds their windows to RK45,
/// tests/orbits.rs their orbits to RK45's shooting.
pub fn impacting() -> Vec<gearlube_gpu::schedule::Lane> {
    let pt = |m: Model, rpm: f64, eta: f64, fic: bool| gearlube_gpu::schedule::Lane {
        phys: Physical {
            viscosity: eta,
            ..Physical::default()
        },
        opt: Options {
            model: m,
            film_in_contact: fic,
            ..Options::default()
        },
        speeds: vec![rpm],
        ..gearlube_gpu::schedule::Lane::default()
    };
    vec![
        pt(Model::DNF, 2011.0, 0.25, false),
        pt(Model::DNF, 4507.0, 0.25, false),
        pt(Model::DWF, 2011.0, 0.052, false),
        pt(Model::DWF, 3989.0, 0.052, false),
        pt(Model::MNF, 2011.0, 0.052, false),
        pt(Model::MNF, 3989.0, 0.25, false),
        pt(Model::MNF, 4507.0, 0.052, false),
        pt(Model::MWF, 2011.0, 0.25, false),
        pt(Model::MWF, 3989.0, 0.052, false),
        pt(Model::MWF, 4507.0, 0.25, false),
        pt(Model::MNF, 2011.0, 0.052, true),
        pt(Model::MNF, 3989.0, 0.25, true),
        pt(Model::MNF, 4507.0, 0.25, true),
        pt(Model::MWF, 4507.0, 0.052, true),
    ]
}
