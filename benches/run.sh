#!/usr/bin/env bash
# Every benchmark in one run, and the table of the ratios measured in that run:
#
#   bash benches/run.sh
#
# 1. builds the release cdylib and `wafer-fmu`, exports the three archives to
#    target/bench-fmus (the native benches and the fmpy loop use the same archives);
#    figures go to target/bench-results (criterion's, and JSON from the other parts);
# 2. cargo bench: benches/fractional.rs (compressed vs full GL after n samples),
#    benches/fmi.rs (controllers in pure Rust and through the C API, plant and trajectory
#    doStep, the native closed loop of the full scan, and the same loop inside
#    WaferStageTestbed.fmu) and benches/footprint.rs (serialized FMU state sizes, resident
#    memory over 1e7 ANN-FSA samples);
# 3. benches/callgrind.sh: instructions per FMI call (SetReal of 4, the DoStep boundary,
#    GetReal of 1; FMI 2.0 and 3.0) of the controller archive and of the Reference-FMUs'
#    Feedthrough in C (benches/c/reference-fmus), counted by callgrind;
# 4. benches/c: the plant as first written (RK4 at 0.1 ms, every force term at every stage,
#    libm) in plain C, compiled with gcc -O2, against WaferStageTestbed.fmu (unzipped,
#    dlopened) driven from C with one fmi2DoStep over the scan, in alternating rounds;
# 5. benches/fmpy_loop.py with the project's virtualenv (.venv, created from
#    tests/python/requirements.txt when missing): the fmpy FMU2Slave Jacobi loop, and the
#    same loop with a pythonfmu plant;
# 6. benches/closed_loop_py.py: closed_loop() of the Python package (built and installed into
#    .venv when missing) against the wafer-fmu simulate command and fmpy_loop(), per scan;
# 7. benches/me_plant_bench.py: the native loop with the foreign Model Exchange plants of
#    tests/plants against fmpy's own CVode of the same plant and input;
# 8. prints the table (and writes it to target/bench-results/table.md).
#
# Criterion's figures are the medians of target/bench-results/criterion/*/new/estimates.json.
# The ratios with a target for two sides of one process (fractional flatness, full GL vs
# compressed, C API vs pure Rust, Model Exchange vs co-simulation) are decided on interleaved
# measurements that alternate
# the two sides in short bursts (printed at the end of the fractional and fmi benches):
# other load on this 2-core machine (a build) then shifts both sides alike. Takes about
# 3 minutes.
set -euo pipefail
cd "$(dirname "$0")/.."

out=target/bench-results
dist=target/bench-fmus
rm -rf "$out"
mkdir -p "$out"
export CRITERION_HOME="$PWD/$out/criterion"
export WAFER_BENCH_OUT="$PWD/$out"     # the benches write their JSON figures here

echo "== Build and export the archives to $dist"
cargo build --release
./target/release/wafer-fmu export --out "$dist"
export WAFER_FMU_DIST="$PWD/$dist"

echo "== cargo bench"
cargo bench --bench fractional --bench fmi --bench footprint

echo "== instructions per FMI call (callgrind)"
bash benches/callgrind.sh "$dist" "$out/callgrind.json"

echo "== plain-C first plant vs WaferStageTestbed driven from C"
cdir=target/bench-c
rm -rf "$cdir"
mkdir -p "$cdir/testbed"
(cd "$cdir/testbed" && unzip -q "$OLDPWD/$dist/WaferStageTestbed.fmu")
gcc -O2 -Wall -o "$cdir/bench_plant" benches/c/bench_plant.c benches/c/plant_rk4.c -ldl -lm
read -r guid vr_current < <(python3 -c '
import sys
import xml.etree.ElementTree as ET
root = ET.parse(sys.argv[1]).getroot()
vr = next(v.get("valueReference") for v in root.iter("ScalarVariable") if v.get("name") == "current")
print(root.get("guid"), vr)
' "$cdir/testbed/modelDescription.xml")
# 6796 steps of 1 ms: the default scan (6.796 s).
"$cdir/bench_plant" "$PWD/$cdir/testbed" "$guid" "$vr_current" 6796 101 "$out/plant_c.json"

echo "== fmpy loops"
venv=.venv
req=tests/python/requirements.txt
stamp="$venv/.requirements.sha256"
want=$(sha256sum "$req" | cut -d' ' -f1)
if [ ! -x "$venv/bin/python" ] || [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
  python3 -m venv "$venv"
  "$venv/bin/pip" install --quiet --disable-pip-version-check -r "$req"
  echo "$want" > "$stamp"
fi
"$venv/bin/python" benches/fmpy_loop.py --fmus "$dist" --json "$out/fmpy.json"

echo "== closed_loop() of the Python package against wafer-fmu simulate"
if ! (cd / && "$OLDPWD/$venv/bin/python" -c 'import wafer_fmu._native') 2>/dev/null; then
  "$venv/bin/maturin" build --release --quiet --out target/wheels
  "$venv/bin/pip" install --quiet --disable-pip-version-check --no-deps --force-reinstall target/wheels/wafer_fmu-*.whl
fi
(cd / && WAFER_FMU_CACHE="$OLDPWD/target/bench-cache" "$OLDPWD/$venv/bin/python" "$OLDPWD/benches/closed_loop_py.py" \
  --wafer-fmu "$OLDPWD/target/release/wafer-fmu" --json "$OLDPWD/$out/closed_loop_py.json")

echo "== the native loop with foreign Model Exchange plants against fmpy's CVode"
"$venv/bin/python" benches/me_plant_bench.py --fmus "$dist" --json "$out/me_plant.json"

echo
"$venv/bin/python" - "$out" <<'PY'
import json, subprocess, sys
from pathlib import Path

out = Path(sys.argv[1])
crit = out / "criterion"


def ns(bench: str) -> float:
    """Criterion's median [ns per iteration] of `group/function[/value]`."""
    est = json.loads((crit / bench / "new" / "estimates.json").read_text())
    return est["median"]["point_estimate"]


def load(name: str) -> dict:
    return json.loads((out / name).read_text())


def cpu() -> str:
    for line in subprocess.run(["lscpu"], capture_output=True, text=True).stdout.splitlines():
        if line.startswith("Model name:"):
            return line.split(":", 1)[1].strip()
    return "unknown"


def t(v: float) -> str:
    for unit, f in (("s", 1e9), ("ms", 1e6), ("us", 1e3)):
        if v >= f:
            return f"{v / f:.3g} {unit}"
    return f"{v:.3g} ns"


fmpy, foot = load("fmpy.json"), load("footprint.json")
pf, pc = load("paired_fractional.json"), load("paired_fmi.json")
rows = []  # (what, figure, target, met)


def row(what, figure, target="", met=None):
    rows.append((what, figure, target, "" if met is None else ("yes" if met else "**no**")))


sizes = [1000, 10000, 100000, 1000000]
comp = {n: ns(f"fractional/compressed/{n}") for n in sizes}
full = {n: ns(f"fractional/full_gl/{n}") for n in sizes}
for n in sizes:
    row(f"fractional push after n = {n:.0e} samples: compressed / full GL", f"{t(comp[n])} / {t(full[n])}")
row("fractional: compressed at 1e6 / at 1e3",
    f"{comp[1000000] / comp[1000]:.3f}x (interleaved: {pf['compressed_1e6_ns']:.1f} / "
    f"{pf['compressed_1e3_ns']:.1f} ns = {pf['flatness']:.3f}x)",
    "<= 1.1x", pf["flatness"] <= 1.1)
row("fractional: full GL / compressed at 1e5",
    f"{full[100000] / comp[100000]:.0f}x (interleaved: {pf['full_over_compressed_1e5']:.0f}x)",
    "> 1000x", pf["full_over_compressed_1e5"] > 1000)
row("fractional: full GL / compressed at 1e6", f"{full[1000000] / comp[1000000]:.0f}x")

for alg in ("PID", "SMC", "FOSTA", "ANN_FSA"):
    r, c, p = ns(f"controller_rust/{alg}"), ns(f"controller_capi/{alg}"), pc[alg]
    target, met = ("<= 1.5x", p["ratio"] <= 1.5) if alg == "ANN_FSA" else ("", None)
    row(f"controller {alg}: C API (SetReal x4 + DoStep + GetReal x1) / pure Rust step",
        f"{t(c)} / {t(r)} = {c / r:.2f}x (interleaved: {p['capi_ns']:.0f} / {p['rust_ns']:.0f} ns = "
        f"{p['ratio']:.2f}x, overhead {p['capi_ns'] - p['rust_ns']:.0f} ns)", target, met)
cg = load("callgrind.json")
for v, (set_, step, get) in {2: ("fmi2SetReal", "fmi2DoStep", "fmi2GetReal"),
                             3: ("fmi3SetFloat64", "fmi3DoStep", "fmi3GetFloat64")}.items():
    w, f = cg[f"fmi{v}"]["wafer"], cg[f"fmi{v}"]["feedthrough"]
    row(f"C boundary per exchange, FMI {v}.0, ANN_FSA controller (callgrind instructions): {set_} of 4 + "
        f"{step} less the model's step + {get} of 1 / the same calls on the Reference-FMUs' Feedthrough (C, gcc -O2)",
        f"{w['set_4']:.0f} + {w['do_step_boundary']:.0f} + {w['get_1']:.0f} = {w['boundary']:.0f} / "
        f"{f['set_4']:.0f} + {f['do_step']:.0f} + {f['get_1']:.0f} = {f['boundary']:.0f} "
        f"(the model's step {w['model_do_step']:.0f}, the law {w['law']:.0f})",
        "below Feedthrough", w["boundary"] < f["boundary"])
row("plant fmi2DoStep (1 ms, DOPRI5)", t(ns("model_capi/plant_doStep")))
pcj = load("plant_c.json")
row("first plant in plain C (RK4 at 0.1 ms, every term at every stage, libm sin/tanh), per 1 ms step",
    t(pcj["c_plant_ns"]))
row("WaferStageTestbed driven from C (trajectory, ANN-FSA, DOPRI5 plant), one fmi2DoStep per scan: "
    "per 1 ms step / first plant in C",
    f"{t(pcj['testbed_ns'])} / {t(pcj['c_plant_ns'])} = {pcj['ratio']:.2f}x (interleaved, median of "
    f"{pcj['rounds']} rounds)", "<= 0.3x", pcj["ratio"] <= 0.3)
row("trajectory fmi2DoStep (1 ms)", t(ns("model_capi/trajectory_doStep")))

scan = ns("closed_loop/native_scan")
steps = fmpy["fmpy"]["steps"]
sim_time = steps * 1e-3
row("native closed loop, full scan (3 FMUs, master::simulate)",
    f"{t(scan)} per scan, {scan / steps:.0f} ns per step, real-time factor {sim_time / (scan * 1e-9):.0f}")
me, cs = ns("closed_loop_plant/model_exchange"), ns("closed_loop_plant/co_simulation")
pk = pc["plant_kinds"]
row("native closed loop, full scan, plant as Model Exchange (FMI 2.0, DOPRI5 / DOP853 / Radau IIA, rtol 1e-11) / the same plant as co-simulation",
    f"{t(me)} / {t(cs)} = {me / cs:.2f}x (interleaved: {t(pk['me_ns'])} / {t(pk['cs_ns'])} = {pk['ratio']:.2f}x)",
    "<= 3x", pk["ratio"] <= 3)
testbed = crit / "closed_loop" / "testbed_scan"
if testbed.is_dir():
    tb = ns("closed_loop/testbed_scan")
    row("the same loop inside WaferStageTestbed.fmu, one fmi2DoStep per scan",
        f"{t(tb)} per scan, {tb / steps:.0f} ns per step, real-time factor {sim_time / (tb * 1e-9):.0f}; "
        f"fmpy loop / this = {fmpy['fmpy']['median_s'] * 1e9 / tb:.1f}x")
for key, label in (("fmpy", "fmpy FMU2Slave loop"), ("fmpy_pythonfmu_plant", "fmpy loop with pythonfmu plant")):
    f = fmpy[key]["median_s"] * 1e9
    target, met = (">= 100x", f / scan >= 100) if key == "fmpy" else ("", None)
    row(f"{label}, full scan: time / native closed loop",
        f"{t(f)} / {t(scan)} = {f / scan:.1f}x (real-time factor {sim_time / (f * 1e-9):.1f})", target, met)

cl = load("closed_loop_py.json")
row("closed_loop() from Python (native master in process), full scan from the archives / "
    "wafer-fmu simulate (a process, same archives)",
    f"{t(cl['closed_loop']['median_s'] * 1e9)} / {t(cl['cli']['median_s'] * 1e9)} = "
    f"{cl['ratio_closed_loop_cli']:.2f}x (paired, median of {len(cl['cli']['times'])} rounds)",
    "<= 1.2x", cl["ratio_closed_loop_cli"] <= 1.2)
row("fmpy_loop() (the same loop on fmpy) / closed_loop(), full scan from the archives",
    f"{t(cl['fmpy_loop']['median_s'] * 1e9)} / {t(cl['closed_loop']['median_s'] * 1e9)} = "
    f"{cl['fmpy_loop']['median_s'] / cl['closed_loop']['median_s']:.1f}x")

mp = load("me_plant.json")
for plant_id, f in mp["plants"].items():
    row(f"foreign Model Exchange plant {plant_id} (tests/plants), {mp['stop_s']:g} s of the loop at rtol "
        f"{mp['rtol']:g}: fmpy's CVode of the plant alone / the native loop's plant share (the whole loop)",
        f"{t(f['fmpy_s'] * 1e9)} / {t(f['plant_s'] * 1e9)} = {f['ratio_plant']:.1f}x "
        f"(whole loop {t(f['native_s'] * 1e9)}: {f['ratio_loop']:.1f}x)", ">= 30x", f["ratio_plant"] >= 30)

s = foot["state_size"]
for m in s["models"]:
    row(f"serialized FMU state, {m['model']}: after {s['small_samples']:.0e} / {s['large_samples']:.0e} samples",
        f"{m['small']} B / {m['large']} B", "constant", m["small"] == m["large"])
r = foot["rss"]
row(f"VmRSS, ANN_FSA via C API: after {r['small_samples']:.0e} / {r['large_samples']:.0e} samples",
    f"{r['small_kb']} kB / {r['large_kb']} kB ({r['large_kb'] / r['small_kb']:.3f}x)", "flat",
    r["large_kb"] <= 1.05 * r["small_kb"])

nproc = subprocess.run(["nproc"], capture_output=True, text=True).stdout.strip()
lines = [f"CPU: {cpu()} ({nproc} cores)", "",
         "Criterion figures are medians; 'interleaved' figures alternate the two sides in short bursts",
         "(robust to other load on the machine) and decide the targets they are given for.", "",
         "| measurement | figure | target | met |", "| --- | --- | --- | --- |"]
lines += [f"| {a} | {b} | {c} | {d} |" for a, b, c, d in rows]
text = "\n".join(lines)
print(text)
(out / "table.md").write_text(text + "\n")
PY
