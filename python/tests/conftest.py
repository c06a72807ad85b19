"""Shared by the package's tests: the repository, the CLI binary (the one
`cargo test --release` built; built here if it is missing), small configs."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
# where cargo put it: CARGO_TARGET_DIR when set (relative to the workspace,
# as cargo reads it), else the workspace's target/
CLI = ROOT / os.environ.get("CARGO_TARGET_DIR", "target") / "release" / "gearlube-gpu"

# the paper's gear, short windows: a few seconds on the CPU path, every
# model, periodic and impacting points both
SMALL = """
model = "MWF"

[simulation]
discard = 20000
average = 4000

[lubricant]
viscosity = 0.25

[grid]
model = ["DNF", "MWF"]
speed_rpm = [1217.0, 3011.0, 4507.0]
viscosity = [0.052, 0.25]

[diagnostics]
poincare_points = 32
lyapunov = true
harmonics = [1, 2]

[sweep]
speed_rpm = { from = 2500.0, to = 5000.0, ratio = 1.1 }
directions = ["up", "down"]
"""


@pytest.fixture(scope="session")
def cli() -> Path:
    if not CLI.exists():
        subprocess.run(["cargo", "build", "--release", "--bin", "gearlube-gpu"], cwd=ROOT, check=True)
    return CLI


@pytest.fixture()
def small(tmp_path: Path) -> Path:
    p = tmp_path / "small.toml"
    p.write_text(SMALL)
    return p


def run_cli(cli: Path, *args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    return subprocess.run([str(cli), *args], cwd=ROOT, env=env, check=True, capture_output=True, text=True)
