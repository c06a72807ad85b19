"""gearlube: the gearlube-gpu engine from Python, results as pandas DataFrames.

Nonlinear dynamics of lubricated spur-gear pairs (Kim's torsional gear pair
with backlash, mesh stiffness, a hydrodynamic film and friction; models DNF,
DWF, MNF, MWF), thousands of operating points at once on the GPU, with the
CPU path where there is none. Each function is one of the command line's
commands and returns what it would write, as DataFrames with the same
columns and types as its Parquet output:

- ``grid(config)``: one row per operating point of the ``[grid]`` axes
- ``sweep(config)``: speed sweeps with continuation -> ``(rows, jumps)``
- ``trace(config, speed)``: every sample of N mesh cycles, per model
- ``basins(config, speed)``: the basins of attraction of one point
- ``orbit(config, speed)``: one periodic orbit and its Floquet multipliers
- ``check(config)``: the GPU against the CPU's RK45, with tolerances
- ``devices()``, ``bench()``: the adapters, the throughput

``config`` is a path to a TOML file, TOML text, or a dict in the TOML's
shape (``load_config`` reads a file into one) whose axis values may be
lists, ranges or numpy arrays::

    import numpy as np, gearlube
    cfg = gearlube.load_config("configs/paper.toml")
    cfg["grid"]["speed_rpm"] = np.geomspace(1500, 7000, 64)
    df = gearlube.grid(cfg)          # a DataFrame, df.attrs["manifest"]

Text columns (model, status, motion, ...) are categorical; metrics computed
in f32 stay float32; ``period`` and ``diverged_sample`` are nullable
integers; an empty CSV field is a missing value. Errors are
``ConfigError`` (a ``ValueError``: ``.key``, ``.value``, the CLI's message)
and ``RunError``; Ctrl-C stops a run after its chunk in flight and raises
``KeyboardInterrupt``. Every command takes ``stop=``, a callable returning
true or a ``threading.Event``, which stops it the same way from code (from
another thread too, where Ctrl-C never arrives) and raises ``Stopped``.
The GIL is released while the engine runs.
"""

from __future__ import annotations

import dataclasses
import json
import os
import threading
import warnings
from collections.abc import Mapping
from typing import Any, Callable, Optional, Sequence, Tuple, Union

import numpy as np
import pandas as pd

from . import _native

__version__: str = _native.__version__

__all__ = [
    "grid",
    "sweep",
    "trace",
    "basins",
    "orbit",
    "branches",
    "check",
    "devices",
    "bench",
    "load_config",
    "Orbit",
    "ConfigError",
    "RunError",
    "Stopped",
    "GearlubeWarning",
]

Config = Union[str, "os.PathLike[str]", Mapping]
Progress = Union[bool, Callable[[int, int], Any]]
Stop = Union[None, Callable[[], Any], threading.Event]


class ConfigError(ValueError):
    """An invalid config or argument: nothing was computed.

    ``str(e)`` is the command line's message; ``key`` names what is wrong
    as the CLI does (``"[grid] speed_rpm"``, ``"--resolution"``), ``value``
    is what the config or the call gave there (None where it gave none),
    ``file`` the config's file (``<dict>`` or ``<string>`` for one given
    in the call).
    """

    def __init__(self, message: str, key: str = "", file: str = "", value: Any = None):
        super().__init__(message)
        self.key: Optional[str] = key or None
        self.file: str = file
        self.value: Any = value


class RunError(RuntimeError):
    """A run that failed after it started (a backend that would not open,
    a lane the driver stopped short, an I/O error): the command line's
    message, causes included."""


class Stopped(RuntimeError):
    """The run was stopped by its ``stop=`` (a callable that returned true,
    an Event that was set) after its chunk in flight: nothing is returned,
    the process goes on as before. Not a ``RunError``: nothing failed.
    (Ctrl-C raises ``KeyboardInterrupt``, as Python does.)"""


class GearlubeWarning(UserWarning):
    """What the command line prints as ``warning:`` (the CPU path taken for
    a missing adapter, a chunk cut to the loop budget, ...)."""


# ---------------------------------------------------------------- configs


def _plain(x: Any, where: str = "") -> Any:
    """A config value as JSON takes it: numpy arrays, ranges and tuples as
    lists, numpy scalars as Python numbers."""
    if isinstance(x, Mapping):
        return {str(k): _plain(v, f"{where}.{k}" if where else str(k)) for k, v in x.items()}
    if isinstance(x, np.ndarray):
        return [_plain(v, where) for v in x.tolist()]
    if isinstance(x, (list, tuple, range)):
        return [_plain(v, where) for v in x]
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, os.PathLike):
        return os.fspath(x)
    if isinstance(x, (str, bool, int, float)):
        return x
    # the key as the CLI names it: "[table] key", or "key" at the top
    table, _, rest = where.partition(".")
    key = f"[{table}] {rest}" if rest else table
    raise ConfigError(
        f"<dict>: {key}: {x!r} ({type(x).__name__}) is not a config value: "
        "a number, a string, a boolean, a list or a table",
        key=key,
        file="<dict>",
        value=x,
    )


def _source(config: Config) -> Tuple[str, str, str]:
    """(kind, source, label) for the native module."""
    if isinstance(config, Mapping):
        return "json", json.dumps(_plain(config)), "<dict>"
    if isinstance(config, os.PathLike):
        p = os.fspath(config)
        return "path", p, p
    if isinstance(config, str):
        # TOML text has a line break or an '='; a path has neither
        if "\n" in config or ("=" in config and not os.path.exists(config)):
            return "toml", config, "<string>"
        return "path", config, config
    raise TypeError(
        f"config: a path, TOML text or a dict, not {type(config).__name__}"
    )


def _as_dict(config: Config) -> dict:
    if isinstance(config, Mapping):
        return json.loads(json.dumps(_plain(config)))
    kind, source, label = _source(config)
    return json.loads(_call(_native.config_json, config, kind, source, label))


def load_config(path: Union[str, "os.PathLike[str]"]) -> dict:
    """The config file at ``path`` as a dict in the TOML's shape, checked
    as the command line checks it (a ``ConfigError`` if it is not valid).
    Edit a key and pass the dict to any command::

        cfg = gearlube.load_config("configs/paper.toml")
        cfg["simulation"]["precision"] = "f64"
        gearlube.grid(cfg)
    """
    p = os.fspath(path)
    return json.loads(_call(_native.config_json, p, "path", p, p))


def _toml_dict(config: Config) -> Optional[dict]:
    """The config as a dict, even an invalid one, for ConfigError.value."""
    try:
        if isinstance(config, Mapping):
            return dict(config)
        try:
            import tomllib  # Python >= 3.11
        except ImportError:  # pragma: no cover - older Pythons
            try:
                import tomli as tomllib  # type: ignore
            except ImportError:
                return None
        kind, source, _ = _source(config)
        if kind == "path":
            with open(source, "rb") as f:
                return tomllib.load(f)
        return tomllib.loads(source)
    except Exception:
        return None


def _lookup(d: Optional[Mapping], key: Optional[str]) -> Any:
    """The value at a ConfigError's key: ``[table] name`` or ``name``."""
    if d is None or not key:
        return None
    key = key.strip()
    path = []
    if key.startswith("["):
        table, _, rest = key[1:].partition("]")
        path = [table.strip()] + [p for p in rest.strip().split(".") if p]
    else:
        path = [p for p in key.split(".") if p]
    cur: Any = d
    for p in path:
        if isinstance(cur, Mapping) and p in cur:
            cur = cur[p]
        else:
            return None
    return cur


def _call(fn: Callable, config: Any, *args: Any, flags: Optional[Mapping] = None) -> Any:
    """Calls the native module, filling a ConfigError's ``value``."""
    try:
        return fn(*args)
    except ConfigError as e:
        if e.value is None:
            if flags and e.key in flags:
                e.value = flags[e.key]
            else:
                e.value = _lookup(_toml_dict(config), e.key)
        raise


# ---------------------------------------------------------------- results


def _frame(columns: list) -> pd.DataFrame:
    """The native columns as a DataFrame, on the very bytes the engine
    handed over (no copy: numpy views of each column's bytearray)."""
    data = {}
    for name, (kind, a, b) in columns:
        if kind == "f64":
            data[name] = np.frombuffer(a, dtype=np.float64)
        elif kind == "f32":
            data[name] = np.frombuffer(a, dtype=np.float32)
        elif kind in ("i32", "i64"):
            values = np.frombuffer(a, dtype=np.int32 if kind == "i32" else np.int64)
            data[name] = pd.arrays.IntegerArray(values, np.frombuffer(b, dtype=np.bool_))
        elif kind == "cat":
            data[name] = pd.Categorical.from_codes(np.frombuffer(a, dtype=np.int32), categories=b)
        else:  # pragma: no cover - the native module's kinds are the above
            raise RunError(f"column {name}: unknown kind {kind}")
    # copy=False: one block per column, no consolidation into a 2-D copy
    return pd.DataFrame(data, copy=False)


def _warn(ws: Sequence[str]) -> None:
    for w in ws:
        warnings.warn(w, GearlubeWarning, stacklevel=3)


def _table(result: tuple, **attrs: Any) -> pd.DataFrame:
    columns, manifest, ws = result
    _warn(ws)
    df = _frame(columns)
    df.attrs["manifest"] = json.loads(manifest)
    df.attrs.update(attrs)
    return df


class _Bar:
    """Progress through tqdm (a notebook widget under Jupyter) where it is
    installed; none where it is not."""

    def __init__(self, what: str):
        self.what = what
        self.bar = None
        try:
            from tqdm.auto import tqdm
        except ImportError:
            self.tqdm = None
        else:
            self.tqdm = tqdm

    def __call__(self, done: int, total: int) -> None:
        if self.tqdm is None:
            return
        if self.bar is None:
            self.bar = self.tqdm(total=total, desc=self.what, unit="sample", unit_scale=True, leave=False)
        self.bar.total = total
        self.bar.update(done - self.bar.n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _progress(progress: Progress, what: str) -> Tuple[Optional[Callable], Callable[[], None]]:
    if progress is True:
        bar = _Bar(what)
        return (bar if bar.tqdm is not None else None), bar.close
    if progress is False or progress is None:
        return None, lambda: None
    if callable(progress):
        return progress, lambda: None
    raise TypeError("progress: True, False or a callable(done, total)")


def _stop(stop: Stop) -> Optional[Callable[[], Any]]:
    """``stop=`` as the native module asks it: a callable, polled between
    the engine's waits (every 0.1 s) with the GIL held."""
    if stop is None:
        return None
    is_set = getattr(stop, "is_set", None)
    if callable(is_set):
        return is_set
    if callable(stop):
        return stop
    raise TypeError(f"stop: a callable returning bool or a threading.Event, not {type(stop).__name__}")


def _running(
    what: str, progress: Progress, stop: Stop, fn: Callable, config: Any, *args: Any, flags=None
):
    cb, close = _progress(progress, what)
    try:
        return _call(fn, config, *args, cb, _stop(stop), flags=flags)
    finally:
        close()


# ---------------------------------------------------------------- commands


def grid(
    config: Config,
    *,
    backend: str = "auto",
    adapter: Optional[str] = None,
    starts: Optional[int] = None,
    all_starts: bool = False,
    progress: Progress = True,
    stop: Stop = None,
) -> pd.DataFrame:
    """Every combination of the config's ``[grid]`` axes, as ``gearlube-gpu
    grid`` runs it: one row per instance, from static equilibrium.

    Parameters
    ----------
    config : path, TOML text or dict
        The run (``load_config`` gives the dict of a file).
    backend : "auto", "gpu" or "cpu"
        ``auto``: the GPU where an adapter exists and the work repays its
        start-up, else the CPU path (with a GearlubeWarning when there is
        no adapter); ``GEARLUBE_REQUIRE_GPU=1`` makes it the GPU or an error.
    adapter : str, optional
        The adapter whose name contains this text (``devices()`` lists them).
    starts : int, optional
        ``[starts] count``: more than 1 runs each point from that many
        initial states, one row per attractor found (the census).
    all_starts : bool
        With ``starts``: one row per start, with its attractor.
    progress : bool or callable
        A tqdm bar where tqdm is installed; or ``callable(done, total)``.
    stop : callable or threading.Event, optional
        Asked every 0.1 s while the run goes (``stop()``, ``event.is_set()``):
        true stops it after its chunk in flight, as Ctrl-C does, and raises
        ``Stopped``; from any thread.

    Returns
    -------
    pandas.DataFrame
        The CLI's CSV columns, typed as its Parquet file; the run manifest
        in ``df.attrs["manifest"]``.
    """
    kind, source, label = _source(config)
    if starts is not None:
        # the count goes into the config, where it is checked as the file's
        config = _as_dict(config)
        config.setdefault("starts", {})["count"] = starts
        kind, source, _ = _source(config)
    return _table(
        _running(
            "grid", progress, stop, _native.grid, config, kind, source, label, backend, adapter,
            all_starts, flags={"backend": backend},
        )
    )


def sweep(
    config: Config,
    *,
    backend: str = "auto",
    adapter: Optional[str] = None,
    progress: Progress = True,
    stop: Stop = None,
) -> Tuple[pd.DataFrame, pd.DataFrame]:
    """Speed sweeps with continuation over the config's ``[sweep]``, as
    ``gearlube-gpu sweep``: each lane walks its speeds up or down carrying
    its state and mesh phase. ``backend``, ``adapter``, ``progress`` and
    ``stop`` as for ``grid``.

    Returns
    -------
    (rows, jumps) : (pandas.DataFrame, pandas.DataFrame)
        ``rows``: one per (lane, speed) with its ``direction``, the
        manifest in ``rows.attrs["manifest"]``; ``jumps``: one per lane
        pair, the jump-up and jump-down speeds and the overlap (the CLI's
        ``<name>_jumps.csv``).
    """
    rows, jumps, manifest, ws = _running(
        "sweep", progress, stop, _native.sweep, config, *_source(config), backend, adapter,
        flags={"backend": backend},
    )
    _warn(ws)
    r, j = _frame(rows), _frame(jumps)
    r.attrs["manifest"] = json.loads(manifest)
    j.attrs["manifest"] = r.attrs["manifest"]
    return r, j


def trace(
    config: Config,
    speed: float,
    *,
    branch: Optional[str] = None,
    cycles: int = 20,
    progress: Progress = True,
    stop: Stop = None,
) -> pd.DataFrame:
    """Every sample of ``cycles`` mesh cycles at ``speed`` (rpm), one model
    after another (the ``model`` column), as ``gearlube-gpu trace``: t, ψ,
    DTE, its rate, the drive-flank gap, the contact state, the forces.

    ``branch`` ("up" or "down") reaches the point along the ``[sweep]``
    speeds, on that branch of a hysteresis loop. ``progress`` and ``stop``
    as for ``grid`` (a trace stops within its window, every 4096 samples).
    """
    return _table(
        _running(
            "trace", progress, stop, _native.trace, config, *_source(config), float(speed), branch,
            int(cycles), flags={"--speed": speed, "branch": branch, "--cycles": cycles},
        )
    )


def basins(
    config: Config,
    speed: float,
    *,
    resolution: int = 64,
    backend: str = "auto",
    adapter: Optional[str] = None,
    progress: Progress = True,
    stop: Stop = None,
) -> pd.DataFrame:
    """The basins of attraction at ``speed`` (rpm): ``resolution`` ×
    ``resolution`` starts over the ``[starts]`` ranges, each with its
    attractor (``gearlube-gpu basins``); the attractors' legend in
    ``df.attrs["manifest"]["basins"]["legend"]``. ``backend``, ``adapter``,
    ``progress`` and ``stop`` as for ``grid``."""
    return _table(
        _running(
            "basins", progress, stop, _native.basins, config, *_source(config), float(speed),
            int(resolution), backend, adapter,
            flags={"--speed": speed, "--resolution": resolution, "backend": backend},
        )
    )


@dataclasses.dataclass
class Orbit:
    """A periodic orbit refined by shooting (``orbit``)."""

    #: DTE (m) and its rate (m/s) at the fixed point, mesh phase 0
    dte: float
    rate: float
    #: mesh cycles per period
    period: int
    converged: bool
    #: |P_N(x) - x| (m) and the Newton iterations it took
    residual: float
    iterations: int
    #: the two Floquet multipliers
    multipliers: Tuple[complex, complex]
    stable: bool
    #: "stable", or how it is unstable ("unstable: a saddle, ...")
    kind: str
    floquet_exponent: float
    #: one period from the fixed point: t_s, dte, dte_rate
    trace: pd.DataFrame
    manifest: dict


def branches(
    config: Config,
    *,
    backend: str = "auto",
    adapter: Optional[str] = None,
    progress: Progress = True,
    stop: Stop = None,
) -> Tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    """Every periodic branch of each ``[branches]`` family followed in speed
    by pseudo-arclength continuation, stable or not, as ``gearlube-gpu
    branches``: folds, period doublings (switched onto up to
    ``max_period``), tori and grazings located on them. The config needs
    mesh-locked stepping, contact located and, on the GPU, f64. ``backend``,
    ``adapter``, ``progress`` and ``stop`` as for ``grid``; progress counts
    in thousandths: a unit per family whose branches are all followed, and
    one more for the stable points' averaging windows where they run
    (``metrics = "window"``, the default), so it reads full only at the end.

    Returns
    -------
    (points, events, overlap) : three pandas.DataFrame
        ``points``: one row per continuation point (``branch``, ``parent``,
        ``period``, ``speed_rpm``, ``dte``, ``stable``, the multipliers,
        ``odte`` …), the manifest in ``points.attrs["manifest"]``;
        ``events``: one per event (``kind``: fold, period-doubling,
        neimark-sacker, grazing, end); ``overlap``: per family the speed
        intervals where two or more stable orbits coexist.
    """
    pts, evs, ovl, manifest, ws = _running(
        "branches", progress, stop, _native.branches, config, *_source(config), backend,
        adapter, flags={"backend": backend},
    )
    _warn(ws)
    p, e, o = _frame(pts), _frame(evs), _frame(ovl)
    p.attrs["manifest"] = json.loads(manifest)
    e.attrs["manifest"] = p.attrs["manifest"]
    o.attrs["manifest"] = p.attrs["manifest"]
    return p, e, o


def orbit(
    config: Config,
    speed: float,
    *,
    start: Optional[Tuple[float, float]] = None,
    period: Optional[int] = None,
    backend: str = "auto",
    adapter: Optional[str] = None,
    stop: Stop = None,
) -> Orbit:
    """One periodic orbit at ``speed`` (rpm) refined by shooting from a
    guess at mesh phase 0, stable or not (``gearlube-gpu orbit``).

    ``start``: the guess ``(DTE in m, rate in m/s)``; by default the
    config's window from static equilibrium, its last section point and
    its period. ``period``: mesh cycles per period (default: the window's).
    ``stop`` as for ``grid`` (between the window's chunks and the Newton
    iterations).
    """
    t = _table(
        _call(
            _native.orbit, config, *_source(config), float(speed),
            None if start is None else (float(start[0]), float(start[1])),
            None if period is None else int(period), backend, adapter, _stop(stop),
            flags={"--speed": speed, "--period": period, "--start": start, "backend": backend},
        )
    )
    man = t.attrs["manifest"]
    o = man["orbit"]
    mu = tuple(complex(re, im) for re, im in o["multipliers"])
    return Orbit(
        dte=o["dte"],
        rate=o["rate"],
        period=o["period"],
        converged=o["converged"],
        residual=o["residual_m"],
        iterations=o["iterations"],
        multipliers=mu,  # type: ignore[arg-type]
        stable=o["stability"] == "stable",
        kind=o["kind"],
        floquet_exponent=o["floquet_exponent"],
        trace=t,
        manifest=man,
    )


def check(
    config: Config, samples: int = 8, *, adapter: Optional[str] = None, stop: Stop = None
) -> pd.DataFrame:
    """``samples`` instances of the grid (stratified over every model and
    axis) on the GPU and on the CPU's adaptive RK45 in f64, side by side
    (``gearlube-gpu check``): a row per instance with the relative
    difference of each metric, both motions and exponents, and whether it
    is ``within`` the tolerances. The verdict is ``df.attrs["passed"]``,
    the reasons ``df.attrs["failures"]``, the tolerances in
    ``df.attrs["manifest"]``. Needs a GPU adapter. ``stop`` as for
    ``grid``."""
    df = _table(
        _call(_native.check, config, *_source(config), int(samples), adapter, _stop(stop))
    )
    df.attrs["passed"] = df.attrs["manifest"]["passed"]
    df.attrs["failures"] = df.attrs["manifest"]["failures"]
    return df


def devices() -> pd.DataFrame:
    """The adapters wgpu sees, the one chosen by default first: name,
    backend, device_type, driver, shader_f64 (f64 in shaders)."""
    rows = json.loads(_native.devices())
    return pd.DataFrame(rows, columns=["name", "backend", "device_type", "driver", "shader_f64"])


def bench(
    *,
    models: Sequence[str] = ("DNF", "MWF"),
    instances: Sequence[int] = (16384, 131072),
    samples: int = 2000,
    backend: str = "auto",
    precisions: Sequence[str] = ("f32", "f64"),
    repeat: int = 3,
    adapter: Optional[str] = None,
    stop: Stop = None,
) -> pd.DataFrame:
    """Instance-steps per second per backend and precision on this machine
    (``gearlube-gpu bench``), with the GPU/CPU ratio from the same run
    (``vs_cpu``); the whole report in ``df.attrs["report"]``. A warning
    (as a GearlubeWarning) comes once per measurement, not per repeat.
    ``stop`` as for ``grid``."""
    report, ws = _call(
        _native.bench, None, list(models), [int(n) for n in instances], int(samples), backend,
        list(precisions), int(repeat), adapter, _stop(stop),
    )
    _warn(ws)
    r = json.loads(report)
    df = pd.DataFrame(r["entries"])
    df.attrs["report"] = r
    return df
