#!/usr/bin/env bash
# Instructions per FMI call, counted by callgrind (they do not drift with other load):
#
#   bash benches/callgrind.sh [DIST [OUT.json]]
#
# DIST holds the exported archives (default target/bench-fmus, exported when missing);
# OUT.json defaults to target/bench-results/callgrind.json. benches/c/exchange.c drives one
# sample exchange per 1 ms step, N times: SetReal of 4 inputs, DoStep, GetReal of 1 output
# (fmi3SetFloat64, fmi3DoStep, fmi3GetFloat64 for FMI 3.0), on
#
# * WaferStageController.fmu (ANN_FSA) through fmi2* and through fmi3*: the inclusive count
#   of each exported function divided by N; the DoStep boundary is fmi*DoStep less the
#   model's own step (`<ControllerModel as Model>::do_step`: the control law and its
#   inputs and outputs), the law alone `<AnnFsa as Controller>::step`;
# * the Modelica Reference-FMUs' Feedthrough (benches/c/reference-fmus, gcc -O2), FMI 2.0
#   and 3.0, with the same calls (inputs Float64_continuous_input and
#   Float64_discrete_input, each twice; output Float64_continuous_output): its doStep
#   integrates nothing, so the whole call is its boundary.
#
# and, per 1 ms step of the default scan (6796 steps), WaferStageTestbed.fmu (ANN_FSA)
# driven from C by benches/c/bench_plant.c (one fmi2DoStep over the whole scan) against
# the first plant in plain C (benches/c/plant_rk4.c: plant_rk4_advance_to and the sensor
# reading), only the timed round counted (-DBENCH_CALLGRIND): the testbed's step split
# into the plant (`PlantModel::advance`, its step), the controller (`<ControllerModel as
# Model>::do_step`) and the rest (trajectory, exchange, metrics).
set -euo pipefail
cd "$(dirname "$0")/.."

dist=$(realpath -m "${1:-target/bench-fmus}")
json=${2:-target/bench-results/callgrind.json}
n=2000
work=target/bench-callgrind
command -v valgrind >/dev/null || { echo "callgrind.sh: valgrind is not installed" >&2; exit 1; }
if [ ! -f "$dist/WaferStageController.fmu" ] || [ ! -f "$dist/WaferStageTestbed.fmu" ]; then
  cargo build --release
  ./target/release/wafer-fmu export --out "$dist"
fi
rm -rf "$work"
mkdir -p "$work/controller" "$work/testbed" "$(dirname "$json")"
(cd "$work/controller" && unzip -q "$dist/WaferStageController.fmu")
(cd "$work/testbed" && unzip -q "$dist/WaferStageTestbed.fmu")

gcc -O2 -Wall -o "$work/exchange" benches/c/exchange.c -ldl -lm
rf=benches/c/reference-fmus
for v in 2 3; do
  gcc -O2 -shared -fPIC -DFMI_VERSION=$v -DDISABLE_PREFIX -I"$rf" -o "$work/Feedthrough$v.so" \
    "$rf/fmi${v}Functions.c" "$rf/model.c" "$rf/cosimulation.c"
done

read -r guid vr2 vr3 < <(python3 -c '
import sys
import xml.etree.ElementTree as ET
root = ET.parse(sys.argv[1]).getroot()
vr = {v.get("name"): int(v.get("valueReference")) for v in root.iter("ScalarVariable")}
ins = ["position_measured", "reference_position", "reference_velocity", "reference_acceleration"]
# FMI 3.0 value references: Reals from 1000, Integers and Enumerations from 2000 (description::fmi3_vr).
print(root.get("guid"),
      ",".join(str(vr[i]) for i in ins) + ":" + str(vr["current"]) + ":" + str(vr["algorithm"]) + "=4",
      ",".join(str(1000 + vr[i]) for i in ins) + ":" + str(1000 + vr["current"]) + ":" + str(2000 + vr["algorithm"]) + "=4")
' "$work/controller/modelDescription.xml")
lib="$PWD/$work/controller/binaries/linux64/WaferStageController.so"
feedthrough='{37B954F1-CC86-4D8F-B97F-C7C36F6670D2}'

profile() { # NAME LIB VERSION TOKEN INS:OUT[:INT=VALUE]
  local name=$1 so=$2 version=$3 token=$4 spec=$5
  IFS=: read -r ins out int <<<"$spec"
  valgrind --tool=callgrind --callgrind-out-file="$work/$name.out" \
    "$work/exchange" "$so" "$version" "$token" "$n" "$ins" "$out" ${int:+"$int"} >/dev/null 2>"$work/$name.log" ||
    { cat "$work/$name.log" >&2; exit 1; }
  callgrind_annotate --inclusive=yes --threshold=100 "$work/$name.out" >"$work/$name.txt"
}
profile wafer2 "$lib" 2 "$guid" "$vr2"
profile wafer3 "$lib" 3 "$guid" "$vr3"
profile feedthrough2 "$PWD/$work/Feedthrough2.so" 2 "$feedthrough" "7,9,7,9:8"
profile feedthrough3 "$PWD/$work/Feedthrough3.so" 3 "$feedthrough" "7,9,7,9:8"

scan=6796
gcc -O2 -Wall -DBENCH_CALLGRIND -o "$work/bench_plant" benches/c/bench_plant.c benches/c/plant_rk4.c -ldl -lm
read -r tguid tvr < <(python3 -c '
import sys
import xml.etree.ElementTree as ET
root = ET.parse(sys.argv[1]).getroot()
print(root.get("guid"), next(v.get("valueReference") for v in root.iter("ScalarVariable") if v.get("name") == "current"))
' "$work/testbed/modelDescription.xml")
valgrind --tool=callgrind --collect-atstart=no --dump-instr=no --callgrind-out-file="$work/testbed.out" \
  "$work/bench_plant" "$PWD/$work/testbed" "$tguid" "$tvr" "$scan" 1 "$work/testbed.json" >/dev/null 2>"$work/testbed.log" ||
  { cat "$work/testbed.log" >&2; exit 1; }
callgrind_annotate --inclusive=yes --threshold=100 "$work/testbed.out" >"$work/testbed.txt"

python3 - "$work" "$n" "$json" "$scan" <<'PY'
import json, re, sys
from pathlib import Path

work, n, out, scan = Path(sys.argv[1]), int(sys.argv[2]), Path(sys.argv[3]), int(sys.argv[4])
line = re.compile(r"^\s*([\d,]+)\s+\([^)]*\)\s+(?:\S*?:)?(.*?) \[[^]]*\]$")


def inclusive(name: str) -> dict:
    """Inclusive instruction counts of every function in `name`'s profile."""
    counts = {}
    for text in (work / f"{name}.txt").read_text().splitlines():
        m = line.match(text)
        if m:
            counts[m.group(2)] = counts.get(m.group(2), 0) + int(m.group(1).replace(",", ""))
    return counts


def per_call(counts: dict, function: str) -> float:
    hits = [c for f, c in counts.items() if f == function or f.endswith(function)]
    if len(hits) != 1:
        sys.exit(f"callgrind.sh: expected one function {function!r} in the profile, found {len(hits)}")
    return hits[0] / n


result = {"exchanges": n}
for v, (set_, step, get) in {2: ("fmi2SetReal", "fmi2DoStep", "fmi2GetReal"),
                             3: ("fmi3SetFloat64", "fmi3DoStep", "fmi3GetFloat64")}.items():
    w, f = inclusive(f"wafer{v}"), inclusive(f"feedthrough{v}")
    model = per_call(w, "ControllerModel as wafer_fmu::fmi2::model::Model>::do_step")
    law = per_call(w, "AnnFsa as wafer_core::control::Controller>::step")
    wafer = {"set_4": per_call(w, set_), "do_step": per_call(w, step), "get_1": per_call(w, get),
             "model_do_step": model, "law": law}
    wafer["do_step_boundary"] = wafer["do_step"] - model
    wafer["boundary"] = wafer["set_4"] + wafer["do_step_boundary"] + wafer["get_1"]
    ref = {"set_4": per_call(f, set_), "do_step": per_call(f, step), "get_1": per_call(f, get)}
    ref["boundary"] = ref["set_4"] + ref["do_step"] + ref["get_1"]
    result[f"fmi{v}"] = {"wafer": wafer, "feedthrough": ref}
    print(f"FMI {v}.0 instructions per call: {set_} of 4 {wafer['set_4']:.0f} (Feedthrough {ref['set_4']:.0f}), "
          f"{step} boundary {wafer['do_step_boundary']:.0f} (Feedthrough {ref['do_step']:.0f}), "
          f"{get} of 1 {wafer['get_1']:.0f} (Feedthrough {ref['get_1']:.0f}); "
          f"the model's step {model:.0f}, the law {law:.0f}")
t = inclusive("testbed")
testbed = {k: per_call(t, f) * n / scan for k, f in {
    "step": "TestbedModel as wafer_fmu::fmi2::model::Model>::do_step",
    "plant": "wafer_fmu::models::plant::PlantModel::advance",
    "controller": "ControllerModel as wafer_fmu::fmi2::model::Model>::do_step",
    "c_plant_advance": "plant_rk4_advance_to",
    "c_plant_reading": "plant_rk4_measured_position"}.items()}
testbed["rest"] = testbed["step"] - testbed["plant"] - testbed["controller"]
testbed["c_plant"] = testbed.pop("c_plant_advance") + testbed.pop("c_plant_reading")
testbed["ratio"] = testbed["step"] / testbed["c_plant"]
result["testbed_scan"] = testbed
print(f"WaferStageTestbed (ANN_FSA) from C, instructions per 1 ms step: {testbed['step']:.0f} (plant "
      f"{testbed['plant']:.0f}, controller {testbed['controller']:.0f}, the rest {testbed['rest']:.0f}); "
      f"the first plant in C {testbed['c_plant']:.0f}; ratio {testbed['ratio']:.3f}")
out.write_text(json.dumps(result, indent=2) + "\n")
PY
