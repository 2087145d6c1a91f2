#!/usr/bin/env bash
# Runs every test: Rust (unit, C-API, integration) and Python (fmpy, fmutool, pythonfmu,
# libcosimpy, the installed package and a downstream test suite in a virtualenv of its
# own). Creates the Python virtualenv from the pinned requirements when missing, and
# builds and installs the Python package (maturin) into it.
set -euo pipefail
cd "$(dirname "$0")/.."

# CI's run (CI=true, as .ci/run sets it, or CI=1): a tool that .ci/run installs and the
# tests miss is a failure, not a skip (the same test in tests/python/conftest.py and
# tests/memcheck).
in_ci() { case "${CI:-}" in true|TRUE|True|1) return 0 ;; *) return 1 ;; esac; }

echo "== Export before the tests (the archives must not depend on which cargo command ran last)"
cargo build --release --bins --lib
./target/release/wafer-fmu export --ssp --out target/export-before >/dev/null

echo "== Rust tests"
cargo test --release --all-targets

echo "== Build, and the examples"
cargo build --release --bins --lib --examples
./target/release/examples/closed_loop

echo "== Export after the tests: byte-identical archives"
./target/release/wafer-fmu export --ssp --out target/export-after >/dev/null
for f in target/export-before/*; do
  cmp "$f" "target/export-after/$(basename "$f")" || { echo "$(basename "$f") differs after cargo test" >&2; exit 1; }
done
echo "identical: $(ls target/export-before | tr '\n' ' ')"

if rustup target list --installed 2>/dev/null | grep -q x86_64-pc-windows-gnu && command -v x86_64-w64-mingw32-gcc >/dev/null; then
  echo "== The win64 library and host (cross-compiled)"
  cargo build --release -p wafer-fmu --lib --example loop_trace --target x86_64-pc-windows-gnu
elif in_ci; then
  echo "error: CI installs the x86_64-pc-windows-gnu target and mingw-w64 (.ci/run), but they are missing" >&2
  exit 1
else
  echo "== skipped: the win64 cross-build (no x86_64-pc-windows-gnu target or no x86_64-w64-mingw32-gcc; .ci/run installs both)"
fi

# The aarch64-linux library (binaries/aarch64-linux/ of the FMI 3.0 archives) and the host
# that tests/python/test_aarch64.py runs under qemu-user; .cargo/config.toml names the linker.
if rustup target list --installed 2>/dev/null | grep -q aarch64-unknown-linux-gnu && command -v aarch64-linux-gnu-gcc >/dev/null; then
  echo "== The aarch64-linux library and host (cross-compiled)"
  cargo build --release -p wafer-fmu --lib --example loop_trace --target aarch64-unknown-linux-gnu
elif in_ci; then
  echo "error: CI installs the aarch64-unknown-linux-gnu target and gcc-aarch64-linux-gnu (.ci/run), but they are missing" >&2
  exit 1
else
  echo "== skipped: the aarch64-linux cross-build (no aarch64-unknown-linux-gnu target or no aarch64-linux-gnu-gcc; .ci/run installs both)"
fi

echo "== The FMU library links none of the tools' crates"
tree=$(cargo tree -p wafer-fmu -e normal,build --target all --prefix none)
for crate in clap plotters argmin argmin-math indicatif zip libloading tempfile quick-xml dejavu; do
  if grep -q "^$crate v" <<<"$tree"; then
    echo "error: the FMU library (package wafer-fmu) depends on $crate, a crate of the tools:" >&2
    cargo tree -p wafer-fmu -e normal,build --target all -i "$crate" >&2
    exit 1
  fi
done
echo "none of: clap plotters argmin indicatif zip libloading tempfile quick-xml dejavu"

if cargo clippy --version >/dev/null 2>&1; then
  echo "== Every unsafe block of the libraries and the tool states its SAFETY argument (clippy)"
  cargo clippy --release -p wafer-fmu -p wafer-core -p wafer-fmu-tools --lib --bins -- \
    -A clippy::all -D clippy::undocumented_unsafe_blocks
elif in_ci; then
  echo "error: CI installs clippy (.ci/run), but cargo clippy is missing" >&2
  exit 1
else
  echo "== skipped: the SAFETY-comment check (no cargo clippy; .ci/run installs it)"
fi

if rustup target list --installed 2>/dev/null | grep -q thumbv7em-none-eabihf; then
  echo "== The no_std core for a real-time target (thumbv7em-none-eabihf)"
  cargo build --release -p wafer-core --no-default-features --target thumbv7em-none-eabihf
elif in_ci; then
  echo "error: CI installs the thumbv7em-none-eabihf target (.ci/run), but it is missing" >&2
  exit 1
else
  echo "== skipped: the no_std core for thumbv7em-none-eabihf (target not installed; .ci/run installs it)"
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
echo "== The Python package: the wheel (maturin, the extension with the FMU library inside), installed into .venv"
# As `pip install .` builds it: the extension's build script builds the FMU library itself.
wheels=target/wheels
rm -f "$wheels"/wafer_fmu-*.whl
"$venv/bin/maturin" build --release --quiet --out "$wheels"
wheel=$(ls "$wheels"/wafer_fmu-*.whl)
"$venv/bin/pip" install --quiet --disable-pip-version-check --no-deps --force-reinstall "$wheel"
# The tests that import the source folder (PYTHONPATH=python) get the same extension.
native=$(cd / && "$OLDPWD/$venv/bin/python" -c 'import wafer_fmu._native as n; print(n.__file__)')
rm -f python/wafer_fmu/_native*.so
cp "$native" python/wafer_fmu/
echo "installed $(basename "$wheel")"

echo "== Python tests"
export WAFER_FMU_WHEEL="$PWD/$wheel"
export WAFER_FMU_DIST="$PWD/$dist"
export WAFER_FMU_DIST3="$PWD/$dist/fmi3"
export WAFER_FMU_BIN="$PWD/target/release/wafer-fmu"
"$venv/bin/python" -m pytest -q -rsx tests/python
