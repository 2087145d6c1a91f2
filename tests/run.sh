#!/usr/bin/env bash
# Runs every test: Rust (unit, C-API, integration) and Python (fmpy, fmutool, pythonfmu,
# libcosimpy). Creates the Python virtualenv from the pinned requirements when missing.
set -euo pipefail
cd "$(dirname "$0")/.."

echo "== Rust tests"
cargo test --release --all-targets

echo "== Build, and the examples"
cargo build --release --bins --lib --examples
./target/release/examples/closed_loop

if rustup target list --installed 2>/dev/null | grep -q x86_64-pc-windows-gnu && command -v x86_64-w64-mingw32-gcc >/dev/null; then
  echo "== The win64 library and host (cross-compiled)"
  cargo build --release --lib --example loop_trace --target x86_64-pc-windows-gnu
fi

echo "== Export the FMUs for the Python tests"
dist=target/test-fmus
./target/release/wafer-fmu export --out "$dist"
./target/release/wafer-fmu export --fmi-version 3 --out "$dist/fmi3"

echo "== Python virtualenv"
venv=.venv
req=tests/python/requirements.txt
stamp="$venv/.requirements.sha256"
want=$(sha256sum "$req" | cut -d' ' -f1)
if [ ! -x "$venv/bin/python" ] || [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
  python3 -m venv "$venv"
  "$venv/bin/pip" install --quiet --disable-pip-version-check -r "$req"
  echo "$want" > "$stamp"
fi

echo "== Python tests"
export WAFER_FMU_DIST="$PWD/$dist"
export WAFER_FMU_DIST3="$PWD/$dist/fmi3"
export WAFER_FMU_BIN="$PWD/target/release/wafer-fmu"
"$venv/bin/python" -m pytest -q -rsx tests/python
