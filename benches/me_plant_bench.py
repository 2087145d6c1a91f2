"""The native loop with a foreign Model Exchange plant against fmpy's own CVode on the same plant.

For each test plant of ``tests/plants`` (built here by ``tests/python/foreign_plants.py``)
as FMI 2.0 Model Exchange:

* ``native``: one ``wafer-fmu simulate --plant X.fmu --plant-interface me`` run of the
  closed loop (trajectory, controller and the plant integrated by the native master),
  timed with ``time.perf_counter`` around the process, the best of ``--repeat`` runs;
* ``fmpy``: ``fmpy.simulate_fmu(fmi_type="ModelExchange", solver="CVode")`` of the plant
  alone over the same span, at the same relative tolerance, with the plant's input taken
  from the native run's trace (the controller's current through the same mapping, held
  over each 1 ms step), the archive extracted beforehand; the best of ``--repeat`` runs.

The native time includes the process start, the unpacking of three archives and the
controller and trajectory: ``ratio (loop)`` understates the plant's integration speed-up.
``of which the plant`` subtracts the same run with the project's own WaferStagePlant
(Co-Simulation), the loop's own cost; ``ratio (plant)`` compares that with fmpy. Prints
one Markdown table row per plant (target: native at least 10x faster).

When the binary has no ``--plant-interface`` option the FMI 2.0 Co-Simulation build of the
same plant stands in for the native row (marked ``cs2``), against the same fmpy CVode run.

Run with the project's virtualenv::

    .venv/bin/python benches/me_plant_bench.py [--bin target/release/wafer-fmu] [--fmus DIR]
        [--stop 0.5] [--rtol 1e-10] [--repeat 5]

DIR defaults to ``$WAFER_FMU_DIST`` or ``target/test-fmus``.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "python"))

import fmpy  # noqa: E402
import numpy as np  # noqa: E402

import foreign_plants as fp  # noqa: E402
from conftest import load_csv  # noqa: E402


def best_of(repeat: int, fn) -> tuple[float, object]:
    best, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bin", default=os.environ.get("WAFER_FMU_BIN", str(REPO / "target/release/wafer-fmu")))
    ap.add_argument("--fmus", default=os.environ.get("WAFER_FMU_DIST", str(REPO / "target/test-fmus")))
    ap.add_argument("--stop", type=float, default=0.5)
    ap.add_argument("--rtol", type=float, default=1e-10, help="relative tolerance of both integrators")
    ap.add_argument("--algorithm", default="PID")
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()

    help_text = subprocess.run([args.bin, "simulate", "--help"], capture_output=True, text=True).stdout
    has_me = "--plant-interface" in help_text
    has_rtol = "--plant-rtol" in help_text
    if not has_me:
        print(f"note: {args.bin} simulate has no --plant-interface; the FMI 2.0 Co-Simulation build stands in "
              "for the native Model Exchange row", file=sys.stderr)

    work = Path(tempfile.mkdtemp(prefix="me-plant-bench-"))
    # The loop's own cost: the same run with the project's WaferStagePlant (Co-Simulation).
    base_cmd = [args.bin, "simulate", "--fmus", args.fmus, "--set", f"controller.algorithm={args.algorithm}",
                "--stop", repr(args.stop), "--csv", str(work / "baseline.csv")]
    print("| plant | native plant | native loop [ms] | of which the plant [ms] | fmpy CVode, plant alone [ms] "
          "| ratio (loop) | ratio (plant) |")
    print("| --- | --- | ---: | ---: | ---: | ---: | ---: |")
    for plant_id in fp.PLANTS:
        kind = "me2" if has_me else "cs2"
        native_fmu = fp.build(plant_id, kind, work)
        me_fmu = fp.build(plant_id, "me2", work) if kind != "me2" else native_fmu
        csv = work / f"{plant_id}.csv"
        cmd = [args.bin, "simulate", "--fmus", args.fmus, "--plant", str(native_fmu), *fp.map_args(plant_id),
               "--set", f"controller.algorithm={args.algorithm}", "--stop", repr(args.stop), "--csv", str(csv)]
        if has_me:
            cmd += ["--plant-interface", "me"] + (["--plant-rtol", repr(args.rtol)] if has_rtol else [])

        def native():
            p = subprocess.run(cmd, capture_output=True, text=True)
            assert p.returncode == 0, f"{' '.join(cmd)}:\n{p.stdout}{p.stderr}"

        # Alternately, so that a change of the machine's load hits both alike.
        t_native = t_base = float("inf")
        for _ in range(args.repeat):
            t_native = min(t_native, best_of(1, native)[0])
            t_base = min(t_base, best_of(1, lambda: subprocess.run(base_cmd, capture_output=True, check=True))[0])

        # The recorded input: the controller's current through the mapping, held per step.
        trace = load_csv(csv)
        name, factor = fp.port(fp.MAPS[plant_id]["current"])
        breaks = list(trace["time"][:-1])
        values = list(trace["current"][:-1] * factor)
        signal = fp.piecewise_input(name, breaks, values, args.stop)
        unzipped = fmpy.extract(str(me_fmu))

        def cvode():
            return fmpy.simulate_fmu(unzipped, fmi_type="ModelExchange", solver="CVode",
                                     relative_tolerance=args.rtol, start_time=0.0, stop_time=args.stop,
                                     output_interval=1e-3, input=signal, output=["x_mm"])

        t_fmpy, res = best_of(args.repeat, cvode)
        # The two runs are of the same plant under the same input.
        pos = np.interp(trace["time"], res["time"], res["x_mm"] * 1e-3)
        dev = np.max(np.abs(pos - trace["position"]))
        t_plant = t_native - t_base
        label = "ME" if has_me else "cs2 (stand-in)"
        plant_cols = (f"{1e3 * t_plant:.1f}", f"{t_fmpy / t_plant:.1f}x") if t_plant > 0 else ("n/a", "n/a")
        print(f"| {plant_id} | {label} | {1e3 * t_native:.1f} | {plant_cols[0]} | {1e3 * t_fmpy:.1f} "
              f"| {t_fmpy / t_native:.1f}x | {plant_cols[1]} |")
        print(f"  (position of fmpy's run against the native trace: {dev:.2e} m)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
