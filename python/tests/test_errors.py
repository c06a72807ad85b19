"""Every documented exception, raised; Ctrl-C; the GIL released; warnings;
the stubs and the runtime saying the same."""

from __future__ import annotations

import _thread
import ast
import inspect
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


@pytest.mark.parametrize("backend", ["cpu", "gpu"])
def test_keyboard_interrupt_stops_a_long_run(backend, small):
    t = threading.Timer(1.0, _thread.interrupt_main)
    t0 = time.monotonic()
    t.start()
    with pytest.raises(KeyboardInterrupt):
        gearlube.grid(LONG, backend=backend, progress=False)
    took = time.monotonic() - t0
    t.join()
    # the stop comes after the chunk in flight: seconds, not the minutes
    # the run would take
    assert took < 6.0, took
    # and the process goes on as before
    assert gearlube.grid(small, backend=backend, progress=False).shape[0] == 12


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
