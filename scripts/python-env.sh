#!/usr/bin/env bash
# The Python package's environment: target/python-venv with the module built
# in (maturin, release) and what its tests and the notebook import. Run by
# scripts/test.sh; by hand it is the README's "Python" set-up for a
# developer (a user needs only `pip install ./python`).
set -euo pipefail
cd "$(dirname "$0")/.."
venv=target/python-venv
py=${PYTHON:-python3}
if ! "$py" -c 'import venv, ensurepip' 2>/dev/null; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    echo "installing python3-venv for the Python package's tests"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq python3-venv >/dev/null
  fi
fi
[ -x "$venv/bin/python" ] || "$py" -m venv "$venv"
"$venv/bin/python" -m pip install -q --disable-pip-version-check \
  "maturin>=1.5,<2" numpy pandas pyarrow pytest tqdm ipywidgets matplotlib nbclient nbformat ipykernel
# the extension, built with the workspace's target directory (the engine's
# dependencies are already compiled by cargo test --release) and installed
# into the environment
(cd python && VIRTUAL_ENV="$PWD/../$venv" PATH="$PWD/../$venv/bin:$PATH" \
  maturin develop --release --quiet)
"$venv/bin/python" -c 'import gearlube; print("gearlube", gearlube.__version__, "built into", __import__("sys").prefix)'
