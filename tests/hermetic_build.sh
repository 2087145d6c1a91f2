#!/usr/bin/env bash
# The product built from a fresh clone on what the README says a machine needs (the Rust
# toolchain, a C compiler, Python 3.11) and nothing more: in a private mount namespace
# (unshare -m, as root), /dev/null is bound over cmake, ctest, llvm-config, clang, bindgen
# and pkg-config and over every libclang shared library, and each LLVM folder is covered by
# an empty tmpfs. There it runs
#   1. the main job, `cargo run --release` (export, the experiment), checked against the
#      README's block of what it prints;
#   2. `wafer-fmu simulate --plant` with a Model-Exchange-only plant (argument 1: an FMI 2.0
#      Model Exchange archive; its mapping in the arguments after it);
#   3. `pip install .` into a new virtualenv, and the loop from Python through it.
# Usage: bash tests/hermetic_build.sh PLANT.fmu --map ... [--map ...]
# Needs unshare and mount (util-linux) and root. Takes a build from clean (a few minutes).
set -euo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
plant=$(realpath "$1")
shift
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
git clone --quiet "$repo" "$work/src"
export WORK="$work" PLANT="$plant" MAP="$*"

unshare -m bash -euo pipefail <<'INSIDE'
mount --make-rprivate /
# Each tool by every name it is reached through (PATH, versioned names), and each libclang,
# resolved to its file: /dev/null is bound over each file once.
files=$(
  for name in cmake ctest cpack llvm-config clang clang++ bindgen pkg-config pkgconf; do
    for dir in ${PATH//:/ } /usr/bin /usr/local/bin; do
      for f in "$dir/$name" "$dir/$name"-[0-9]*; do
        [ -e "$f" ] && readlink -f "$f"
      done
    done
  done
  find /usr/lib /usr/local/lib -name 'libclang*.so*' -type f 2>/dev/null
  true
)
hidden=()
for f in $(sort -u <<<"$files"); do
  mount --bind /dev/null "$f"
  hidden+=("$f")
done
for d in /usr/lib/llvm-* /usr/local/lib/llvm*; do
  [ -d "$d" ] || continue
  mount -t tmpfs tmpfs "$d"
  hidden+=("$d/")
done
echo "hidden: ${#hidden[@]} paths (${hidden[*]:-none})"
# The hiding itself is checked: no cmake runs, no libclang loads.
if cmake --version >/dev/null 2>&1; then echo "error: cmake still runs" >&2; exit 1; fi
if python3 -c 'import ctypes, ctypes.util, sys
for n in ("clang", "clang-14", "clang-15", "clang-16", "clang-17", "clang-18", "clang-19"):
    p = ctypes.util.find_library(n)
    if p:
        try:
            ctypes.CDLL(p); sys.exit(0)
        except OSError:
            pass
sys.exit(1)'; then
  echo "error: a libclang still loads" >&2
  exit 1
fi
echo "checked: cmake does not run, no libclang loads"

cd "$WORK/src"
export CARGO_TARGET_DIR="$WORK/target"
echo "== 1. cargo run --release (from clean)"
start=$(date +%s)
cargo run --release --quiet > "$WORK/main.out"
echo "built and ran in $(( $(date +%s) - start )) s"
python3 - "$WORK/main.out" README.md <<'PY'
import re, sys
out = open(sys.argv[1]).read()
readme = open(sys.argv[2]).read()
blocks = re.findall(r"```text\n(wrote dist/ScanTrajectory.fmu\n.*?)```", readme, re.S)
if not blocks:
    sys.exit("error: README.md has no block of the main job's output")
if out != blocks[0]:
    import difflib
    sys.stderr.writelines(difflib.unified_diff(blocks[0].splitlines(True), out.splitlines(True), "README", "main job"))
    sys.exit("error: the main job's output differs from the README's block")
print("the main job printed the README's block")
PY

echo "== 2. simulate --plant with a Model-Exchange-only plant"
# shellcheck disable=SC2086
"$CARGO_TARGET_DIR/release/wafer-fmu" simulate --plant "$PLANT" $MAP --set controller.algorithm=PID --stop 0.5 --csv "$WORK/me.csv" 2> "$WORK/me.err" | tee "$WORK/me.out"
cat "$WORK/me.err"
grep -q "Model Exchange (integrated by" "$WORK/me.err"
grep -q "^rms_error_m=" "$WORK/me.out"

echo "== 3. pip install . (a new virtualenv)"
python3 -m venv "$WORK/venv"
"$WORK/venv/bin/pip" install --quiet --disable-pip-version-check .
cd "$WORK"
"$WORK/venv/bin/python" - <<'PY'
import os
import numpy as np
import wafer_fmu
roles = dict(m.split("=", 1) for m in os.environ["MAP"].replace("--map ", "").split())
trace = wafer_fmu.closed_loop(controller=wafer_fmu.archive("WaferStageController"), plant=os.environ["PLANT"],
                              map=roles, start_values={"controller.algorithm": "PID"}, stop=0.5)
command = np.genfromtxt(os.path.join(os.environ["WORK"], "me.csv"), delimiter=",", names=True)
for column in ("time", "measured", "position", "current"):
    if not np.array_equal(trace[column], command[column]):
        raise SystemExit(f"error: closed_loop()'s {column} differs from the command's")
print(f"pip install . : wafer_fmu {wafer_fmu.__version__}; closed_loop() with the plant equals the command's "
      f"{len(trace['time'])} samples bit for bit")
PY
INSIDE
echo "hermetic build: passed"
