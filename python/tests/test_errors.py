"""Every documented exception, raised; Ctrl-C; the GIL released; warnings;
the stubs and the runtime saying the same."""

from __future__ import annotations

import _thread
import ast
import contextlib
import inspect
import signal
import subprocess
import sys
import threading
import time
import warnings
from pathlib import Path

import pytest

import gearlube

from conftest import ROOT


def test_config_error_names_the_key_and_the_value():
    with pytest.raises(gearlube.ConfigError) as e:
        gearlube.grid({"model": "DNF", "grid": {"speed_rpm": [1000.0, -5.0]}}, backend="cpu",
                      progress=False)
    assert isinstance(e.value, ValueError)
    assert e.value.key == "[grid] speed_rpm"
    assert e.value.value == [1000.0, -5.0]
    assert e.value.file == "<dict>"
    # the CLI's one-line message, less its "error: "
    assert str(e.value) == "<dict>: [grid] speed_rpm: -5 is not allowed: speeds must be positive (rpm)"


def test_config_error_of_a_file_has_the_file_and_its_value(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text('model = "XNF"\n')
    with pytest.raises(gearlube.ConfigError) as e:
        gearlube.grid(p, progress=False)
    assert e.value.key == "model" and e.value.value == "XNF" and e.value.file == str(p)
    assert "did you mean" in str(e.value)


def test_config_error_of_toml_text_syntax():
    with pytest.raises(gearlube.ConfigError) as e:
        gearlube.grid('model = "DNF"\n[grid\n', progress=False)
    assert e.value.file == "<string>" and "line 2" in str(e.value)


def test_config_error_of_a_missing_file():
    with pytest.raises(gearlube.ConfigError, match="cannot read the config"):
        gearlube.load_config("no/such/config.toml")


def test_config_error_of_a_value_a_config_cannot_hold():
    with pytest.raises(gearlube.ConfigError) as e:
        gearlube.grid({"model": "DNF", "lubricant": {"viscosity": None}}, progress=False)
    assert e.value.key == "[lubricant] viscosity" and e.value.value is None
    assert str(e.value).startswith("<dict>: [lubricant] viscosity: None")


def test_config_error_of_the_call_arguments(small):
    with pytest.raises(gearlube.ConfigError) as e:
        gearlube.grid(small, backend="tpu", progress=False)
    assert e.value.key == "backend" and e.value.value == "tpu"
    with pytest.raises(gearlube.ConfigError) as e:
        gearlube.basins(small, 3011, resolution=1, progress=False)
    assert e.value.key == "--resolution" and e.value.value == 1
    with pytest.raises(gearlube.ConfigError) as e:
        gearlube.trace(small, -3, progress=False)
    assert e.value.key == "--speed" and e.value.value == -3
    with pytest.raises(gearlube.ConfigError):
        gearlube.trace(small, 3011, branch="sideways", progress=False)
    with pytest.raises(gearlube.ConfigError):
        gearlube.grid(small, all_starts=True, progress=False)
    with pytest.raises(gearlube.ConfigError):
        gearlube.bench(models=["XYZ"])
    with pytest.raises(TypeError):
        gearlube.grid(42)


def test_run_error_of_a_run_that_fails(small):
    with pytest.raises(gearlube.RunError, match="no adapter matches"):
        gearlube.grid(small, backend="gpu", adapter="no-such-adapter", progress=False)
    assert isinstance(gearlube.RunError("x"), RuntimeError)


def test_a_failing_progress_callback_stops_the_run(small):
    def boom(done, total):
        raise ZeroDivisionError("from the callback")

    with pytest.raises(ZeroDivisionError):
        gearlube.grid(small, backend="cpu", progress=boom)


def test_warnings_are_python_warnings(small):
    text = small.read_text() + "\n[starts]\ncount = 3\n"
    with pytest.warns(gearlube.GearlubeWarning, match=r"\[starts\] is for grid and basins"):
        gearlube.sweep(text, backend="cpu", progress=False)


# long enough that only the stop can end it in seconds: 1M instances
LONG = ROOT / "configs" / "million_mwf.toml"

# a window of 2e8 samples: minutes for any command, unless it stops (the
# GPU stops between dispatches, a trace within its window)
LONG_WINDOW = """
model = "MWF"
[simulation]
discard = 200000000
average = 2000
[grid]
speed_rpm = [3011.0]
[sweep]
speed_rpm = { from = 2500.0, to = 3500.0, ratio = 1.1 }
"""

# the CPU path stops between lanes: lanes of a second or so, minutes of them
LONG_LANES = """
model = "MWF"
[simulation]
discard = 2000000
average = 2000
[grid]
speed_rpm = { from = 1500.0, to = 7000.0, count = 256 }
[sweep]
speed_rpm = { from = 2500.0, to = 3000.0, ratio = 1.1 }
viscosity = { from = 0.05, to = 1.0, count = 128 }
"""


def long_run(backend: str) -> str:
    return LONG_WINDOW if backend == "gpu" else LONG_LANES


# how long a test waits for the stop it tests before it ends the run by
# the other way (stop= for Ctrl-C, Ctrl-C for stop=) and fails: a failure
# costs seconds, not the run
BOUND = 8.0


@contextlib.contextmanager
def python_sigint_handler():
    """Python's own SIGINT handler for the test's span. A process started
    with SIGINT ignored (a job started with `&` by a script without job
    control, .ci/run) has none: Python installs it only over the default,
    and `_thread.interrupt_main` then does nothing."""
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


def _timers(*pairs):
    ts = [threading.Timer(t, f) for t, f in pairs]
    for t in ts:
        t.start()
    return ts


def ctrl_c_stops(call) -> float:
    """``call(stop)`` with Ctrl-C at 1 s: the seconds until its
    KeyboardInterrupt. A run the interrupt did not stop is ended by
    ``stop`` at BOUND s, and the test fails."""
    fallback = threading.Event()
    with python_sigint_handler():
        t0 = time.monotonic()
        ts = _timers((1.0, _thread.interrupt_main), (BOUND, fallback.set))
        try:
            call(fallback)
        except KeyboardInterrupt:
            return time.monotonic() - t0
        except gearlube.Stopped:
            pytest.fail(f"Ctrl-C did not stop the run: stop= ended it at {BOUND} s")
        else:
            pytest.fail("the run ended before Ctrl-C: make it longer")
        finally:
            for t in ts:
                t.cancel()
                t.join()
    raise AssertionError("unreachable")


def stop_stops(call, stop) -> float:
    """``call(stop)`` with a ``stop`` that says stop at 1 s: the seconds
    until its ``gearlube.Stopped``. A run it did not stop is ended by
    Ctrl-C at BOUND s, and the test fails."""
    with python_sigint_handler():
        t0 = time.monotonic()
        ts = _timers((BOUND, _thread.interrupt_main))
        try:
            call(stop)
        except gearlube.Stopped as e:
            assert "stop" in str(e), e
            return time.monotonic() - t0
        except KeyboardInterrupt:
            pytest.fail(f"stop= did not stop the run: Ctrl-C ended it at {BOUND} s")
        else:
            pytest.fail("the run ended before its stop: make it longer")
        finally:
            for t in ts:
                t.cancel()
                t.join()
    raise AssertionError("unreachable")


@pytest.mark.parametrize("backend", ["cpu", "gpu"])
def test_keyboard_interrupt_stops_a_long_run(backend, small):
    took = ctrl_c_stops(lambda stop: gearlube.grid(LONG, backend=backend, progress=False, stop=stop))
    # the stop comes after the chunk in flight: seconds, not the minutes
    # the run would take
    assert took < 6.0, took
    # and the process goes on as before
    assert gearlube.grid(small, backend=backend, progress=False).shape[0] == 12


# every command, as it runs on each backend (trace is the CPU path's, check
# the GPU against the CPU's RK45); the CPU's orbit waits for its window, a
# lane of two seconds or so
COMMANDS = {
    "grid": lambda b, stop: gearlube.grid(long_run(b), backend=b, progress=False, stop=stop),
    "sweep": lambda b, stop: gearlube.sweep(long_run(b), backend=b, progress=False, stop=stop),
    "trace": lambda b, stop: gearlube.trace(LONG_WINDOW, 3011, progress=False, stop=stop),
    "basins": lambda b, stop: gearlube.basins(
        long_run(b), 3011, resolution=2 if b == "gpu" else 12, backend=b, progress=False,
        stop=stop,
    ),
    "orbit": lambda b, stop: gearlube.orbit(
        LONG_WINDOW if b == "gpu" else LONG_LANES.replace("2000000", "10000000"), 3011,
        backend=b, stop=stop,
    ),
    "check": lambda b, stop: gearlube.check(LONG_WINDOW, 1, stop=stop),
    "bench": lambda b, stop: gearlube.bench(
        models=["DNF"], instances=[64], samples=4_000_000, backend=b, precisions=["f32"],
        repeat=1, stop=stop,
    ),
}
RUNS = [(c, b) for c in COMMANDS for b in ("cpu", "gpu") if (c, b) not in {("trace", "gpu"), ("check", "cpu")}]


@pytest.mark.parametrize("command,backend", RUNS)
def test_keyboard_interrupt_stops_every_command(command, backend):
    took = ctrl_c_stops(lambda stop: COMMANDS[command](backend, stop))
    assert took < 6.0, took


@pytest.mark.parametrize("command,backend", RUNS)
def test_stop_stops_every_command(command, backend):
    t0 = time.monotonic()
    took = stop_stops(lambda stop: COMMANDS[command](backend, stop), lambda: time.monotonic() - t0 > 1.0)
    assert took < 6.0, took


def test_stop_takes_an_event_and_serves_another_thread(small):
    """A call off the main thread, where Ctrl-C never reaches: its caller
    stops it through a threading.Event."""
    event = threading.Event()
    out = {}
    t0 = time.monotonic()

    def bound(done, total):
        # the run's own end, should the stop not come
        if time.monotonic() - t0 > BOUND:
            raise TimeoutError(f"stop= did not stop the run in {BOUND} s")

    def run():
        try:
            gearlube.grid(LONG, backend="cpu", progress=bound, stop=event)
        except BaseException as e:  # noqa: BLE001 - the test looks at it
            out["error"] = e
        out["took"] = time.monotonic() - t0

    th = threading.Thread(target=run)
    th.start()
    threading.Timer(1.0, event.set).start()
    th.join()
    assert isinstance(out.get("error"), gearlube.Stopped), out
    assert isinstance(out["error"], gearlube.RunError) is False
    assert out["took"] < 6.0, out
    # a stop that is already set stops the run before it starts its work
    with pytest.raises(gearlube.Stopped):
        gearlube.grid(small, backend="cpu", progress=False, stop=event)
    # and the process goes on as before
    assert gearlube.grid(small, backend="cpu", progress=False, stop=threading.Event()).shape[0] == 12
    with pytest.raises(TypeError):
        gearlube.grid(small, backend="cpu", progress=False, stop=42)


def test_a_failing_stop_callable_stops_the_run(small):
    def boom():
        raise ZeroDivisionError("from the stop")

    with pytest.raises(ZeroDivisionError):
        gearlube.grid(small, backend="cpu", progress=False, stop=boom)


def test_ctrl_c_reaches_a_run_started_with_sigint_ignored():
    """What a job started with `&` by a script, or .ci/run, gets: SIGINT and
    SIGQUIT ignored, no terminal. The interrupt test must pass there too
    (it installs Python's handler itself), in seconds."""
    node = "python/tests/test_errors.py::test_keyboard_interrupt_stops_a_long_run[cpu]"

    def ignore():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGQUIT, signal.SIG_IGN)

    t0 = time.monotonic()
    r = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", node],
        cwd=ROOT, stdin=subprocess.DEVNULL, capture_output=True, text=True,
        preexec_fn=ignore, timeout=120,
    )
    took = time.monotonic() - t0
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert "1 passed" in r.stdout, r.stdout[-3000:]
    assert took < 60, took


def test_the_gil_is_released_while_the_engine_runs(small):
    result = {}
    # a run of a second or so
    text = small.read_text().replace("discard = 20000", "discard = 200000")

    def run():
        result["df"] = gearlube.grid(text, backend="cpu", progress=False)

    th = threading.Thread(target=run)
    spins = 0
    th.start()
    t0 = time.monotonic()
    while th.is_alive():
        spins += 1
    took = time.monotonic() - t0
    th.join()
    assert result["df"].shape[0] == 12
    # a thread that held the GIL would leave this loop a few hundred turns
    # (one per switch interval); released, it turns millions of times a second
    assert took > 0.2 and spins / took > 1e5, (spins, took)


def test_threads_run_commands_at_once(small):
    out = [None, None]

    def run(i):
        out[i] = gearlube.grid(small, backend="cpu", progress=False)

    ths = [threading.Thread(target=run, args=(i,)) for i in range(2)]
    for th in ths:
        th.start()
    for th in ths:
        th.join()
    import pandas as pd
    pd.testing.assert_frame_equal(out[0], out[1])


def _stub_signatures():
    tree = ast.parse((Path(gearlube.__file__).parent / "__init__.pyi").read_text())
    sigs = {}
    for node in tree.body:
        if isinstance(node, ast.FunctionDef):
            a = node.args
            names = [x.arg for x in a.args] + ["*"] + [x.arg for x in a.kwonlyargs]
            sigs[node.name] = names
    return sigs


def test_the_stubs_say_what_the_functions_take():
    stubs = _stub_signatures()
    for name in gearlube.__all__:
        obj = getattr(gearlube, name)
        if not inspect.isfunction(obj):
            continue
        sig = inspect.signature(obj)
        names = [p.name for p in sig.parameters.values() if p.kind != p.KEYWORD_ONLY]
        names += ["*"] + [p.name for p in sig.parameters.values() if p.kind == p.KEYWORD_ONLY]
        assert stubs.get(name) == names, name
        assert obj.__doc__ and len(obj.__doc__) > 80, name
