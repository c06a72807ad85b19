"""The DataFrames hold what the CLI writes: value for value, on both
backends. The CLI's CSV prints every number as the shortest text that reads
back to the computed value at its precision, so an f32 column read as f64
and rounded to f32 is the very value the engine computed, and an f64
column reads back exactly: equality here is exact, NaN equal to NaN."""

from __future__ import annotations

import io

import numpy as np
import pandas as pd
import pytest

import gearlube

from conftest import ROOT, run_cli


def read_cli_csv(path) -> pd.DataFrame:
    return pd.read_csv(path, keep_default_na=False, na_values=[""],
                       dtype=str)


def assert_same(df: pd.DataFrame, csv: pd.DataFrame) -> None:
    """Every column of the CLI's CSV, in order, equals the DataFrame's."""
    assert list(df.columns) == list(csv.columns)
    assert len(df) == len(csv)
    for name in csv.columns:
        col, text = df[name], csv[name]
        if isinstance(col.dtype, pd.CategoricalDtype):
            assert col.isna().tolist() == text.isna().tolist(), name
            assert col.astype(object).where(col.notna(), None).tolist() == \
                text.where(text.notna(), None).tolist(), name
        elif isinstance(col.dtype, (pd.Int32Dtype, pd.Int64Dtype)):
            want = pd.array([None if pd.isna(x) else int(x) for x in text], dtype=col.dtype)
            assert col.array.equals(want), name
        elif col.dtype in (np.float32, np.float64):
            want = text.fillna("NaN").map(float).to_numpy(np.float64).astype(col.dtype)
            got = col.to_numpy()
            assert np.array_equal(got, want, equal_nan=True), (
                name, got[~((got == want) | (np.isnan(got) & np.isnan(want)))][:5])
        else:
            raise AssertionError(f"{name}: unexpected dtype {col.dtype}")


@pytest.mark.parametrize("backend", ["cpu", "gpu"])
def test_grid_equals_the_cli_csv(cli, small, tmp_path, backend):
    out = tmp_path / "rows.csv"
    run_cli(cli, "grid", str(small), "--backend", backend, "-o", str(out))
    df = gearlube.grid(small, backend=backend, progress=False)
    assert_same(df, read_cli_csv(out))
    # the dtypes the Parquet file has: f32 metrics on the GPU, f64 on the CPU
    real = np.float32 if backend == "gpu" else np.float64
    assert df["rdte"].dtype == real and df["lyapunov"].dtype == real
    assert df["speed_rpm"].dtype == np.float64
    assert df["period"].dtype == pd.Int32Dtype() and df["diverged_sample"].dtype == pd.Int64Dtype()
    assert isinstance(df["model"].dtype, pd.CategoricalDtype)
    assert df["diverged_sample"].isna().all()
    m = df.attrs["manifest"]
    assert m["command"] == "grid" and m["backend"] == backend and m["rows"] == len(df) == 12


def test_grid_equals_the_cli_parquet(cli, small, tmp_path):
    out = tmp_path / "rows.parquet"
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        pytest.fail("pyarrow is part of the test environment (scripts/test.sh installs it)")
    run_cli(cli, "grid", str(small), "--backend", "gpu", "--format", "parquet", "-o", str(out))
    df = gearlube.grid(small, backend="gpu", progress=False)
    pq = pd.read_parquet(out)
    assert list(pq.columns) == list(df.columns)
    for name in df.columns:
        a, b = df[name], pq[name]
        if isinstance(a.dtype, pd.CategoricalDtype):
            assert a.astype(object).where(a.notna(), None).tolist() == \
                b.astype(object).where(b.notna(), None).tolist(), name
        elif a.dtype in (np.float32, np.float64):
            assert b.dtype == a.dtype, name
            assert np.array_equal(a.to_numpy(), b.to_numpy(), equal_nan=True), name
        else:
            assert a.astype("Int64").tolist() == b.astype("Int64").tolist(), name


def test_census_equals_the_cli_csv(cli, small, tmp_path):
    text = small.read_text() + "\n[starts]\ncount = 4\n"
    cfg = tmp_path / "census.toml"
    cfg.write_text(text)
    for all_starts in (False, True):
        out = tmp_path / f"census_{all_starts}.csv"
        run_cli(cli, "grid", str(cfg), "--backend", "cpu", "-o", str(out),
                *(["--all-starts"] if all_starts else []))
        df = gearlube.grid(small, backend="cpu", starts=4, all_starts=all_starts, progress=False)
        assert_same(df, read_cli_csv(out))
        assert df["attractor"].dtype == pd.Int64Dtype()
        assert df.attrs["manifest"]["census"]["starts_per_point"] == 4
    assert len(df) == 4 * 12


def test_sweep_equals_the_cli_csvs(cli, small, tmp_path):
    out = tmp_path / "sweep.csv"
    run_cli(cli, "sweep", str(small), "--backend", "cpu", "-o", str(out))
    rows, jumps = gearlube.sweep(small, backend="cpu", progress=False)
    assert_same(rows, read_cli_csv(out))
    j = read_cli_csv(tmp_path / "sweep_jumps.csv")
    assert list(jumps.columns) == list(j.columns) and len(jumps) == len(j) == 1
    for name in j.columns:
        if jumps[name].dtype == np.float64:
            want = j[name].fillna("NaN").map(float).to_numpy()
            assert np.array_equal(jumps[name].to_numpy(), want, equal_nan=True), name
    assert set(rows["direction"].astype(str)) == {"up", "down"}


def test_trace_equals_the_cli_csv(cli, small, tmp_path):
    out = tmp_path / "trace.csv"
    run_cli(cli, "trace", str(small), "--speed", "3011", "--cycles", "3", "-o", str(out))
    df = gearlube.trace(small, 3011, cycles=3, progress=False)
    csv = read_cli_csv(out)
    assert list(df.columns) == list(csv.columns)
    assert df["model"].astype(str).unique().tolist() == ["DNF", "MWF"]
    for name in ("t", "dte", "dte_rate", "f_hn_squeeze"):
        want = csv[name].map(float).to_numpy()
        assert np.array_equal(df[name].to_numpy(), want), name
    assert df["pairs"].dtype == pd.Int64Dtype()


def test_basins_equal_the_cli_csv(cli, small, tmp_path):
    # one operating point: the config less its [grid] table
    before, after = small.read_text().split("[grid]")
    text = before + after[after.index("[diagnostics]"):]
    cfg = tmp_path / "point.toml"
    cfg.write_text(text)
    out = tmp_path / "basins.csv"
    run_cli(cli, "basins", str(cfg), "--speed", "3011", "--resolution", "4", "--backend", "cpu",
            "-o", str(out))
    df = gearlube.basins(cfg, 3011, resolution=4, backend="cpu", progress=False)
    assert_same(df, read_cli_csv(out))
    legend = df.attrs["manifest"]["basins"]["legend"]
    assert len(legend) == df["attractor"].nunique() >= 1


def test_dict_config_with_numpy_axes():
    cfg = gearlube.load_config(ROOT / "configs/paper.toml")
    cfg["simulation"].update(discard=4000, average=2000)
    cfg["grid"] = {"model": ["DNF"], "speed_rpm": np.geomspace(1500, 7000, 5),
                   "viscosity": np.array([0.05, 0.25])}
    df = gearlube.grid(cfg, backend="cpu", progress=False)
    assert df.shape[0] == 10
    assert np.allclose(np.sort(df["speed_rpm"].unique()), np.geomspace(1500, 7000, 5), rtol=0,
                       atol=0)
    # ranges and tuples are lists too
    cfg["grid"] = {"model": ("DNF",), "speed_rpm": range(2000, 2600, 200)}
    assert gearlube.grid(cfg, backend="cpu", progress=False).shape[0] == 3


def test_a_dict_a_toml_string_and_a_path_are_one_config(small):
    d = gearlube.load_config(small)
    a = gearlube.grid(small, backend="cpu", progress=False)
    b = gearlube.grid(small.read_text(), backend="cpu", progress=False)
    c = gearlube.grid(d, backend="cpu", progress=False)
    d2 = gearlube.grid(str(small), backend="cpu", progress=False)
    for x in (b, c, d2):
        pd.testing.assert_frame_equal(a, x)


def test_progress_reaches_the_total(small):
    seen = []
    gearlube.grid(small, backend="cpu", progress=lambda d, t: seen.append((d, t)))
    assert seen, "the callback was called"
    assert all(t == seen[-1][1] for _, t in seen)
    assert [d for d, _ in seen] == sorted(d for d, _ in seen)
    assert seen[-1][0] == seen[-1][1] == 12 * 24000


def test_tqdm_bar_or_none(small, capsys):
    # with tqdm installed (it is in the test environment) the bar shows on
    # stderr and is cleared; progress=False draws nothing
    gearlube.grid(small, backend="cpu", progress=False)
    assert capsys.readouterr().err == ""
    gearlube.grid(small, backend="cpu", progress=True)
    assert "grid" in capsys.readouterr().err


def test_columns_are_not_copied_into_blocks(small):
    df = gearlube.grid(small, backend="cpu", progress=False)
    # one block per column: pandas did not consolidate (copy) them
    assert df._mgr.nblocks == df.shape[1]
    # the float columns are views of the bytes the engine handed over
    base = df["rdte"].to_numpy()
    while getattr(base, "base", None) is not None:
        base = base.base
    assert isinstance(getattr(base, "obj", base), bytearray)


def test_orbit_matches_the_cli(cli, tmp_path):
    out = tmp_path / "orbit.csv"
    r = run_cli(cli, "orbit", "configs/paper.toml", "--speed", "3011", "--backend", "cpu",
                "-o", str(out))
    o = gearlube.orbit(ROOT / "configs/paper.toml", 3011, backend="cpu")
    import json
    m = json.loads((tmp_path / "orbit.manifest.json").read_text())["orbit"]
    assert o.converged and m["converged"]
    assert (o.dte, o.rate, o.period) == (m["dte"], m["rate"], m["period"])
    assert o.multipliers == tuple(complex(*z) for z in m["multipliers"])
    assert o.stable == (m["stability"] == "stable") and o.kind in r.stdout
    csv = read_cli_csv(out)
    assert np.array_equal(o.trace["dte"].to_numpy(), csv["dte"].map(float).to_numpy())


def test_check_returns_the_comparison(small):
    df = gearlube.check(small, samples=2)
    assert len(df) == 2
    assert {"rdte_rel_diff", "odte_rel_diff", "gpu_motion", "reference_motion", "within"} <= set(df.columns)
    assert isinstance(df.attrs["passed"], bool)
    assert df.attrs["passed"] == (df.attrs["failures"] == [])
    assert df.attrs["manifest"]["tolerances"]["rdte"] == 2e-4


def test_devices_and_bench():
    d = gearlube.devices()
    # the test command runs with a software adapter (lavapipe): one at least
    assert len(d) >= 1 and set(d.columns) == {"name", "backend", "device_type", "driver", "shader_f64"}
    b = gearlube.bench(models=["DNF"], instances=[64], samples=100, precisions=["f32"], repeat=1)
    assert set(b["backend"]) >= {"cpu"}
    assert (b["steps_per_s"] > 0).all()
    assert "vs_cpu" in b.columns and b.attrs["report"]["tool"] == "gearlube-gpu"


def test_help_shows_the_parameters():
    import pydoc
    text = pydoc.render_doc(gearlube.grid, renderer=pydoc.plaintext)
    for p in ("backend", "adapter", "starts", "all_starts", "progress", "manifest"):
        assert p in text, p


BRANCHES = """
model = "DNF"
[simulation]
discard = 20000
average = 4000
substeps = 4
contact_profile = "fourier30"
stepping = "mesh-locked"
contact_events = "located"
precision = "f64"
[branches]
speed_rpm = { from = 1900.0, to = 2050.0 }
"""


def test_branches_match_the_cli(cli, tmp_path):
    cfg = tmp_path / "branches.toml"
    cfg.write_text(BRANCHES)
    out = tmp_path / "b.csv"
    run_cli(cli, "branches", str(cfg), "--backend", "cpu", "-o", str(out))
    seen = []
    pts, evs, ovl = gearlube.branches(cfg, backend="cpu", progress=lambda d, t: seen.append((d, t)))
    csv = read_cli_csv(out)
    # progress in thousandths: the one family followed, then the stable
    # points' windows (metrics = "window"); full only at the end, never
    # back (what comes between, the bar's rate limit may leave out:
    # tests/frame.rs checks every step)
    assert seen and all(t == 2000 for _, t in seen), seen[-3:]
    assert seen[-1] == (2000, 2000)
    assert all(a[0] <= b[0] for a, b in zip(seen, seen[1:]))

    assert len(pts) == len(csv) > 10
    assert np.array_equal(pts["speed_rpm"].to_numpy(), csv["speed_rpm"].map(float).to_numpy())
    # the superharmonic's fold pair, a multiplier at +1 at each
    folds = evs[evs["kind"] == "fold"]
    assert len(folds) >= 2
    near = np.minimum(
        np.hypot(folds["multiplier_1_re"] - 1, folds["multiplier_1_im"]),
        np.hypot(folds["multiplier_2_re"] - 1, folds["multiplier_2_im"]),
    )
    assert (near <= 1e-3).all()
    assert pts.attrs["manifest"]["command"] == "branches"
    assert "width_rpm" in ovl.columns
    # a config a continuation cannot run on names its key
    bad = tmp_path / "bad.toml"
    bad.write_text(BRANCHES.replace('stepping = "mesh-locked"', 'stepping = "sample-locked"'))
    with pytest.raises(gearlube.ConfigError) as e:
        gearlube.branches(bad, backend="cpu")
    assert e.value.key == "[simulation] stepping"
