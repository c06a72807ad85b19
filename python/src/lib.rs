//! `gearlube._native`: the engine's commands (`gearlube_gpu::api`) for
//! Python. This is the package's command line, as `cli` is the binary's:
//! it reads the knobs from the environment, runs each command on a thread
//! of its own while the caller's thread waits with the GIL released (a
//! notebook stays responsive, other Python threads run), polls Ctrl-C and
//! the caller's `stop` and reports progress between waits, and hands the
//! result over as columns of plain bytes that `gearlube/__init__.py` wraps
//! into a DataFrame without copying them again.

use gearlube_gpu::api::{self, Run, Table};
use gearlube_gpu::config::Config;
use gearlube_gpu::engine::Backend;
use gearlube_gpu::job::Hooks;
use gearlube_gpu::knobs::Knobs;
use gearlube_gpu::report::frame::{Frame, Values};
use gearlube_gpu::report::trace_rows::Branch;
use gearlube_gpu::session::Failure;
use pyo3::exceptions::{PyKeyboardInterrupt, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyByteArray, PyList, PyTuple};
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// How often the waiting thread takes the GIL back: to check Ctrl-C and
/// move the progress bar.
const POLL: Duration = Duration::from_millis(100);

/// What the worker thread shares with the waiting one.
#[derive(Default)]
struct Shared {
    done: AtomicU64,
    total: AtomicU64,
    stop: AtomicBool,
    warnings: Mutex<Vec<String>>,
}

impl Shared {
    fn progress(&self, d: u64, t: u64) {
        self.total.store(t, Ordering::Relaxed);
        self.done.store(d, Ordering::Relaxed);
    }
    fn warn(&self, w: &str) {
        self.warnings
            .lock()
            .expect("not poisoned")
            .push(w.to_string());
    }
    fn stopped(&self) -> bool {
        self.stop.load(Ordering::SeqCst)
    }
}

/// A Python exception of the package (`gearlube.ConfigError`, `RunError`).
fn package_error<'py, A: pyo3::call::PyCallArgs<'py>>(
    py: Python<'py>,
    class: &str,
    args: A,
) -> PyErr {
    let made = py
        .import("gearlube")
        .and_then(|m| m.getattr(class))
        .and_then(|c| c.call1(args));
    match made {
        Ok(e) => PyErr::from_value(e),
        Err(e) => e,
    }
}

fn failure(py: Python, f: Failure) -> PyErr {
    match &f {
        Failure::Config(e) => package_error(
            py,
            "ConfigError",
            (f.to_string(), e.key.clone(), e.file.clone()),
        ),
        Failure::Input(_) => package_error(py, "ConfigError", (f.to_string(), "", "")),
        Failure::Run(e)
            if e.downcast_ref::<gearlube_gpu::stop::Interrupted>()
                .is_some() =>
        {
            PyKeyboardInterrupt::new_err(f.to_string())
        }
        Failure::Run(_) | Failure::Check(_) => package_error(py, "RunError", (f.to_string(),)),
    }
}

/// The caller's `stop`, asked with the GIL held: true, or what it raised.
fn asked(stop: Option<&Bound<PyAny>>) -> PyResult<bool> {
    match stop {
        Some(f) => f.call0()?.is_truthy(),
        None => Ok(false),
    }
}

/// Runs `work` on its own thread, the GIL released while it goes; between
/// waits of `POLL`, calls `progress(done, total)`, asks the caller's
/// `stop()` and checks for Ctrl-C. Ctrl-C, a stop that says true, and a
/// callback that raises each stop the work after its chunk in flight;
/// once it has, Ctrl-C and a callback's exception are raised, a stop as
/// `gearlube.Stopped` (a run that ended before it saw the stop returns
/// what it made). A stop already true stops the run before it starts.
/// Warnings are returned for the caller to issue.
fn drive<T: Send>(
    py: Python,
    progress: Option<&Bound<PyAny>>,
    stop: Option<&Bound<PyAny>>,
    work: impl FnOnce(&Shared) -> Result<T, Failure> + Send,
) -> PyResult<(T, Vec<String>)> {
    if asked(stop)? {
        return Err(stopped(py));
    }
    let shared = Shared::default();
    let mut raised: Option<PyErr> = None;
    let mut told = false;
    let result = std::thread::scope(|s| {
        let handle = s.spawn(|| work(&shared));
        let mut last = (u64::MAX, u64::MAX);
        loop {
            py.detach(|| {
                let t0 = Instant::now();
                while !handle.is_finished() && t0.elapsed() < POLL {
                    std::thread::sleep(Duration::from_millis(5));
                }
            });
            if raised.is_none() {
                let now = (
                    shared.done.load(Ordering::Relaxed),
                    shared.total.load(Ordering::Relaxed),
                );
                if let Some(cb) = progress.filter(|_| now != last && now.1 > 0) {
                    if let Err(e) = cb.call1(now) {
                        shared.stop.store(true, Ordering::SeqCst);
                        raised = Some(e);
                    }
                    last = now;
                }
            }
            if raised.is_none() && !told {
                match asked(stop) {
                    Ok(false) => {}
                    Ok(true) => {
                        shared.stop.store(true, Ordering::SeqCst);
                        told = true;
                    }
                    Err(e) => {
                        shared.stop.store(true, Ordering::SeqCst);
                        raised = Some(e);
                    }
                }
            }
            if raised.is_none()
                && let Err(e) = py.check_signals()
            {
                shared.stop.store(true, Ordering::SeqCst);
                raised = Some(e);
            }
            if handle.is_finished() {
                break;
            }
        }
        handle.join()
    });
    let warnings = std::mem::take(&mut *shared.warnings.lock().expect("not poisoned"));
    if let Some(e) = raised {
        return Err(e);
    }
    match result {
        Ok(Ok(t)) => Ok((t, warnings)),
        Ok(Err(Failure::Run(e)))
            if told
                && e.downcast_ref::<gearlube_gpu::stop::Interrupted>()
                    .is_some() =>
        {
            Err(stopped(py))
        }
        Ok(Err(f)) => Err(failure(py, f)),
        Err(_) => Err(package_error(
            py,
            "RunError",
            ("the engine's thread panicked",),
        )),
    }
}

/// `gearlube.Stopped`: the caller's `stop` ended the run.
fn stopped(py: Python) -> PyErr {
    package_error(
        py,
        "Stopped",
        ("stopped by its stop= after the chunk in flight",),
    )
}

/// The config from the package: a file's path, TOML text, or JSON of a
/// dict in the TOML's shape; `label` names it in messages.
fn config(py: Python, kind: &str, source: &str, label: &str) -> PyResult<Config> {
    let c = match kind {
        "path" => gearlube_gpu::config::load(std::path::Path::new(source)),
        "toml" => api::config_from_toml(source, label),
        "json" => api::config_from_json(source, label),
        _ => return Err(PyValueError::new_err(format!("config kind {kind:?}"))),
    };
    c.map_err(|e| failure(py, Failure::Config(e)))
}

fn backend(py: Python, name: &str) -> PyResult<Backend> {
    match name {
        "auto" => Ok(Backend::Auto),
        "gpu" => Ok(Backend::Gpu),
        "cpu" => Ok(Backend::Cpu),
        _ => Err(package_error(
            py,
            "ConfigError",
            (
                format!("backend: {name:?} is not a backend: \"auto\", \"gpu\" or \"cpu\""),
                "backend",
                "",
            ),
        )),
    }
}

fn bytes_of<T: bytemuck::Pod>(py: Python, v: Vec<T>) -> Bound<PyByteArray> {
    PyByteArray::new(py, bytemuck::cast_slice(&v))
}

/// The frame as `[(name, kind, data, extra)]`, each column's vector freed
/// as soon as its bytes are made: at most one column is held twice.
fn columns<'py>(py: Python<'py>, frame: Frame) -> PyResult<Bound<'py, PyList>> {
    let out = PyList::empty(py);
    for (name, values) in frame.columns {
        let mask = |valid: Vec<bool>| -> Vec<u8> { valid.iter().map(|v| !v as u8).collect() };
        let item: Bound<PyTuple> = match values {
            Values::F64(v) => ("f64", bytes_of(py, v), py.None()).into_pyobject(py)?,
            Values::F32(v) => ("f32", bytes_of(py, v), py.None()).into_pyobject(py)?,
            Values::I32 { values, valid } => (
                "i32",
                bytes_of(py, values),
                bytes_of(py, mask(valid)).into_any().unbind(),
            )
                .into_pyobject(py)?,
            Values::I64 { values, valid } => (
                "i64",
                bytes_of(py, values),
                bytes_of(py, mask(valid)).into_any().unbind(),
            )
                .into_pyobject(py)?,
            Values::Text {
                codes, categories, ..
            } => (
                "cat",
                bytes_of(py, codes),
                PyList::new(py, categories)?.into_any().unbind(),
            )
                .into_pyobject(py)?,
        };
        out.append((name, item))?;
    }
    Ok(out)
}

/// A table as (columns, manifest JSON, warnings).
fn table<'py>(
    py: Python<'py>,
    t: Table,
    warnings: Vec<String>,
) -> PyResult<(Bound<'py, PyList>, String, Vec<String>)> {
    Ok((columns(py, t.frame)?, t.manifest.to_string(), warnings))
}

/// A command that runs lanes: its config and backend parsed, the knobs
/// read, then `work` on the engine's thread (`drive`) with the hooks over
/// the shared progress, stop and warnings.
#[allow(clippy::too_many_arguments)]
fn run_on<T: Send>(
    py: Python,
    kind: &str,
    source: &str,
    label: &str,
    backend_name: &str,
    adapter: Option<String>,
    progress: Option<&Bound<PyAny>>,
    stop: Option<&Bound<PyAny>>,
    work: impl FnOnce(&mut Config, &Run) -> Result<T, Failure> + Send,
) -> PyResult<(T, Vec<String>)> {
    let mut cfg = config(py, kind, source, label)?;
    let backend = backend(py, backend_name)?;
    let knobs = Knobs::from_env();
    drive(py, progress, stop, |s| {
        with_hooks(s, |hooks| {
            let run = Run {
                backend,
                adapter: adapter.as_deref(),
                knobs: &knobs,
                hooks,
            };
            work(&mut cfg, &run)
        })
    })
}

/// The hooks over what the engine's thread shares with the waiting one.
fn with_hooks<T>(s: &Shared, f: impl FnOnce(Hooks) -> T) -> T {
    let progress = |d: u64, t: u64| s.progress(d, t);
    let stop = || s.stopped();
    let warn = |w: &str| s.warn(w);
    f(Hooks {
        progress: &progress,
        stop: &stop,
        warn: &warn,
    })
}

#[pyfunction]
#[pyo3(signature = (kind, source, label, backend_name, adapter, all_starts, progress, stop))]
#[allow(clippy::too_many_arguments)]
fn grid<'py>(
    py: Python<'py>,
    kind: &str,
    source: &str,
    label: &str,
    backend_name: &str,
    adapter: Option<String>,
    all_starts: bool,
    progress: Option<Bound<'py, PyAny>>,
    stop: Option<Bound<'py, PyAny>>,
) -> PyResult<(Bound<'py, PyList>, String, Vec<String>)> {
    let (t, w) = run_on(
        py,
        kind,
        source,
        label,
        backend_name,
        adapter,
        progress.as_ref(),
        stop.as_ref(),
        |cfg, r| api::grid(cfg, all_starts, r),
    )?;
    table(py, t, w)
}

type Two<'py> = (Bound<'py, PyList>, Bound<'py, PyList>, String, Vec<String>);

#[pyfunction]
#[pyo3(signature = (kind, source, label, backend_name, adapter, progress, stop))]
#[allow(clippy::too_many_arguments)]
fn sweep<'py>(
    py: Python<'py>,
    kind: &str,
    source: &str,
    label: &str,
    backend_name: &str,
    adapter: Option<String>,
    progress: Option<Bound<'py, PyAny>>,
    stop: Option<Bound<'py, PyAny>>,
) -> PyResult<Two<'py>> {
    let ((t, jumps), w) = run_on(
        py,
        kind,
        source,
        label,
        backend_name,
        adapter,
        progress.as_ref(),
        stop.as_ref(),
        api::sweep,
    )?;
    Ok((
        columns(py, t.frame)?,
        columns(py, jumps)?,
        t.manifest.to_string(),
        w,
    ))
}

#[pyfunction]
#[pyo3(signature = (kind, source, label, speed, branch, cycles, progress, stop))]
#[allow(clippy::too_many_arguments)]
fn trace<'py>(
    py: Python<'py>,
    kind: &str,
    source: &str,
    label: &str,
    speed: f64,
    branch: Option<String>,
    cycles: u32,
    progress: Option<Bound<'py, PyAny>>,
    stop: Option<Bound<'py, PyAny>>,
) -> PyResult<(Bound<'py, PyList>, String, Vec<String>)> {
    let cfg = config(py, kind, source, label)?;
    let branch = match branch.as_deref() {
        None => None,
        Some("up") => Some(Branch::Up),
        Some("down") => Some(Branch::Down),
        Some(b) => {
            return Err(package_error(
                py,
                "ConfigError",
                (
                    format!("branch: {b:?} is not a branch: \"up\" or \"down\""),
                    "branch",
                    "",
                ),
            ));
        }
    };
    let (t, w) = drive(py, progress.as_ref(), stop.as_ref(), |s| {
        with_hooks(s, |hooks| api::trace(&cfg, speed, branch, cycles, &hooks))
    })?;
    table(py, t, w)
}

#[pyfunction]
#[pyo3(signature = (kind, source, label, speed, resolution, backend_name, adapter, progress, stop))]
#[allow(clippy::too_many_arguments)]
fn basins<'py>(
    py: Python<'py>,
    kind: &str,
    source: &str,
    label: &str,
    speed: f64,
    resolution: u32,
    backend_name: &str,
    adapter: Option<String>,
    progress: Option<Bound<'py, PyAny>>,
    stop: Option<Bound<'py, PyAny>>,
) -> PyResult<(Bound<'py, PyList>, String, Vec<String>)> {
    let (t, w) = run_on(
        py,
        kind,
        source,
        label,
        backend_name,
        adapter,
        progress.as_ref(),
        stop.as_ref(),
        |cfg, r| api::basins(cfg, speed, resolution, r),
    )?;
    table(py, t, w)
}

type Three<'py> = (
    Bound<'py, PyList>,
    Bound<'py, PyList>,
    Bound<'py, PyList>,
    String,
    Vec<String>,
);

#[pyfunction]
#[pyo3(signature = (kind, source, label, backend_name, adapter, progress, stop))]
#[allow(clippy::too_many_arguments)]
fn branches<'py>(
    py: Python<'py>,
    kind: &str,
    source: &str,
    label: &str,
    backend_name: &str,
    adapter: Option<String>,
    progress: Option<Bound<'py, PyAny>>,
    stop: Option<Bound<'py, PyAny>>,
) -> PyResult<Three<'py>> {
    let ((t, events, overlap), w) = run_on(
        py,
        kind,
        source,
        label,
        backend_name,
        adapter,
        progress.as_ref(),
        stop.as_ref(),
        api::branches,
    )?;
    Ok((
        columns(py, t.frame)?,
        columns(py, events)?,
        columns(py, overlap)?,
        t.manifest.to_string(),
        w,
    ))
}

#[pyfunction]
#[pyo3(signature = (kind, source, label, speed, start, period, backend_name, adapter, stop))]
#[allow(clippy::too_many_arguments)]
fn orbit<'py>(
    py: Python<'py>,
    kind: &str,
    source: &str,
    label: &str,
    speed: f64,
    start: Option<(f64, f64)>,
    period: Option<u32>,
    backend_name: &str,
    adapter: Option<String>,
    stop: Option<Bound<'py, PyAny>>,
) -> PyResult<(Bound<'py, PyList>, String, Vec<String>)> {
    let (t, w) = run_on(
        py,
        kind,
        source,
        label,
        backend_name,
        adapter,
        None,
        stop.as_ref(),
        |cfg, r| api::orbit(cfg, speed, start, period, r),
    )?;
    table(py, t, w)
}

#[pyfunction]
#[pyo3(signature = (kind, source, label, samples, adapter, stop))]
fn check<'py>(
    py: Python<'py>,
    kind: &str,
    source: &str,
    label: &str,
    samples: usize,
    adapter: Option<String>,
    stop: Option<Bound<'py, PyAny>>,
) -> PyResult<(Bound<'py, PyList>, String, Vec<String>)> {
    let cfg = config(py, kind, source, label)?;
    let knobs = Knobs::from_env();
    let (t, w) = drive(py, None, stop.as_ref(), |s| {
        with_hooks(s, |hooks| {
            api::check(&cfg, samples, adapter.as_deref(), &knobs, &hooks)
        })
    })?;
    table(py, t, w)
}

/// A config's tables as JSON (a file, TOML text or JSON), checked.
#[pyfunction]
fn config_json(py: Python, kind: &str, source: &str, label: &str) -> PyResult<String> {
    let cfg = config(py, kind, source, label)?;
    serde_json::to_string(&cfg.raw).map_err(|e| PyValueError::new_err(e.to_string()))
}

/// The adapters wgpu sees, the default first, as JSON.
#[pyfunction]
fn devices(py: Python) -> PyResult<String> {
    gearlube_gpu::gpu::context::quiet_loader();
    let list = py.detach(gearlube_gpu::gpu::context::list);
    serde_json::to_string(&list).map_err(|e| PyValueError::new_err(e.to_string()))
}

/// `bench`: the report as JSON.
#[pyfunction]
#[pyo3(name = "bench", signature = (models, instances, samples, backend_name, precisions, repeat, adapter, stop))]
#[allow(clippy::too_many_arguments)]
fn run_bench<'py>(
    py: Python<'py>,
    models: Vec<String>,
    instances: Vec<usize>,
    samples: u32,
    backend_name: &str,
    precisions: Vec<String>,
    repeat: usize,
    adapter: Option<String>,
    stop: Option<Bound<'py, PyAny>>,
) -> PyResult<(String, Vec<String>)> {
    use gearlube_gpu::bench::Arg;
    let (models, precisions) =
        gearlube_gpu::bench::parse_args(&models, &precisions, &instances, samples).map_err(
            |(arg, message)| {
                let key = match arg {
                    Arg::Model => "models",
                    Arg::Precision => "precisions",
                    Arg::Instances => "instances",
                    Arg::Samples => "samples",
                };
                package_error(py, "ConfigError", (format!("{key}: {message}"), key, ""))
            },
        )?;
    let spec = gearlube_gpu::bench::Spec {
        models,
        instances,
        samples,
        backend: backend(py, backend_name)?,
        precisions,
        repeat,
        adapter,
        knobs: Knobs::from_env(),
        ..Default::default()
    };
    let (report, w) = drive(py, None, stop.as_ref(), |s| {
        gearlube_gpu::bench::run(
            &spec,
            &gearlube_gpu::bench::Hooks {
                progress: &|_| {},
                stop: &|| s.stopped(),
                warn: &|w| s.warn(w),
            },
        )
        .map_err(Failure::Run)
    })?;
    Ok((
        serde_json::to_string(&report).map_err(|e| PyValueError::new_err(e.to_string()))?,
        w,
    ))
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    gearlube_gpu::gpu::context::quiet_loader();
    m.add_function(wrap_pyfunction!(grid, m)?)?;
    m.add_function(wrap_pyfunction!(sweep, m)?)?;
    m.add_function(wrap_pyfunction!(trace, m)?)?;
    m.add_function(wrap_pyfunction!(basins, m)?)?;
    m.add_function(wrap_pyfunction!(orbit, m)?)?;
    m.add_function(wrap_pyfunction!(branches, m)?)?;
    m.add_function(wrap_pyfunction!(check, m)?)?;
    m.add_function(wrap_pyfunction!(config_json, m)?)?;
    m.add_function(wrap_pyfunction!(devices, m)?)?;
    m.add_function(wrap_pyfunction!(run_bench, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
