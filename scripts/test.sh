#!/usr/bin/env bash
# The test command of the README: installs the software GPU adapter when no
# Vulkan driver is present, then runs the whole suite in release mode (the
# numeric tests integrate 10^5-sample trajectories).
set -euo pipefail
cd "$(dirname "$0")/.."

if ! ls /usr/share/vulkan/icd.d/*.json >/dev/null 2>&1; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    echo "installing Mesa's lavapipe (software Vulkan) for the GPU tests"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq mesa-vulkan-drivers libvulkan1 >/dev/null
  else
    echo "warning: no Vulkan driver and not root: GPU tests will use wgpu's GL backend if any" >&2
  fi
fi

# a private runtime dir silences the Vulkan loader's two harmless error lines
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$(mktemp -d)}"
chmod 700 "$XDG_RUNTIME_DIR"
# under CI a missing adapter fails the run instead of falling back
if [ "${CI:-}" = "true" ]; then export GEARLUBE_REQUIRE_GPU=1; fi

cargo test --release "$@"
