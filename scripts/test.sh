#!/usr/bin/env bash
# The test command of the README: installs the software GPU adapter when no
# Vulkan driver is present, then runs the whole suite in release mode (the
# numeric tests integrate 10^5-sample trajectories).
set -euo pipefail
cd "$(dirname "$0")/.."

# Mesa's lavapipe (Vulkan, the adapter of the GPU tests) and Mesa's EGL with
# llvmpipe (wgpu's GL backend: the test of an adapter without SHADER_F64)
need=()
ls /usr/share/vulkan/icd.d/*.json >/dev/null 2>&1 || need+=(mesa-vulkan-drivers libvulkan1)
ls /usr/share/glvnd/egl_vendor.d/*mesa*.json >/dev/null 2>&1 || need+=(libegl1 libegl-mesa0 libgl1-mesa-dri)
if [ ${#need[@]} -gt 0 ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    echo "installing Mesa's software adapters for the GPU tests: ${need[*]}"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${need[@]}" >/dev/null
  else
    echo "warning: not root, cannot install ${need[*]}: the GPU tests that need them will fail and say so" >&2
  fi
fi

# a private runtime dir silences the Vulkan loader's two harmless error lines
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$(mktemp -d)}"
chmod 700 "$XDG_RUNTIME_DIR"
# under CI a missing adapter fails the run instead of falling back
if [ "${CI:-}" = "true" ]; then export GEARLUBE_REQUIRE_GPU=1; fi

# as root, tests/slurm.rs also brings up a one-node Slurm cluster
# (scripts/slurm-local.sh: installs slurm-wlm and munge when missing) and
# takes it down again
cargo test --release "$@"

# the Python package (python/): built into a virtual environment of its own
# with maturin, then its tests (pytest) and the notebook, which run against
# the CLI that cargo built above. Arguments given to this script go to
# cargo only; GEARLUBE_SKIP_PYTHON=1 skips this part (a quick Rust-only run).
if [ "${GEARLUBE_SKIP_PYTHON:-}" != 1 ]; then
  ./scripts/python-env.sh
  target/python-venv/bin/python -m pytest -q python/tests
fi
