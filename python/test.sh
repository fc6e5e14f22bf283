#!/usr/bin/env bash
# Builds the Python package (release, as `pip install ./python` does) into a
# virtual environment under the cargo target folder and runs its tests.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$root/target}"
venv="$CARGO_TARGET_DIR/python-venv"
python="${PYTHON:-python3}"

if ! command -v "$python" >/dev/null 2>&1; then
  echo "python/test.sh: $python is missing: the Python package needs Python 3.8 or newer" >&2
  exit 1
fi
if [ ! -x "$venv/bin/python" ]; then
  "$python" -m venv "$venv"
fi
# The venv's tools first on PATH (maturin's build hook runs `maturin`).
export PATH="$venv/bin:$PATH"
"$venv/bin/python" -m pip install -q --disable-pip-version-check maturin numpy pytest
# The venv's maturin builds it (no isolated build environment to download).
"$venv/bin/python" -m pip install -q --disable-pip-version-check --no-build-isolation \
  --force-reinstall --no-deps "$root/python"
cd "$root"
# The command line whose meshes the package's must equal (the build that
# `cargo test --workspace` made, so usually nothing to do).
cargo build -q -p tetralod-cli
export TETRALOD_CLI="$CARGO_TARGET_DIR/debug/tetralod"
"$venv/bin/python" -m pytest python/tests -q
