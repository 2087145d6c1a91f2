#!/usr/bin/env bash
# Regenerates the tuned presets of presets/tuned/ (about a minute on 2 cores).
# Nelder-Mead is a local method: ANN-FSA, which contains FOSTA (gamma = 0), starts from
# FOSTA's tuned gains with a small gamma; started from the paper's gains it stops higher.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release
bin=./target/release/wafer-fmu
$bin tune --controller PID --iterations 60 --out presets/tuned/PID.toml
$bin tune --controller SMC --iterations 100 --out presets/tuned/SMC.toml
$bin tune --controller FOSTA --iterations 200 --out presets/tuned/FOSTA.toml
$bin tune --controller ANN-FSA --iterations 200 --start-from presets/tuned/FOSTA.toml --start gamma=0.01 \
  --out presets/tuned/ANN-FSA.toml
