"""The native loop with a foreign Model Exchange plant against fmpy's own CVode on the same plant.

For each test plant of ``tests/plants`` (built here by ``tests/python/foreign_plants.py``)
as FMI 2.0 Model Exchange:

* ``native``: the closed loop (trajectory, controller and the plant integrated by the native
  master, DOPRI5 / DOP853 / Radau IIA) run by ``wafer_fmu.closed_loop`` in this process, the best of
  ``--repeat`` runs; ``of which the plant``: the median over ``--repeat`` rounds of its time
  minus that of the same loop with the project's own WaferStagePlant (Co-Simulation), the two
  timed one after the other in each round, so what remains is the Model Exchange plant's
  integration and event handling (less the project's plant's own 0.3 us per step), and the
  load of the machine shifts both alike; over the whole scan by default, so that the share
  stands well above the archives' loading, which both runs pay;
* ``fmpy``: ``fmpy.simulate_fmu(fmi_type="ModelExchange", solver="CVode")`` of the plant
  alone over the same span, at the same relative tolerance, with the plant's input taken
  from the native run's trace (the controller's current through the same mapping, held
  over each 1 ms step), the archive extracted beforehand; the best of ``--repeat`` runs.

``ratio (loop)`` compares fmpy's plant alone with the whole native loop (it understates
the native integrator), ``ratio (plant)`` with the plant's share (target: at least 30x).
Prints one Markdown row per plant; ``--json`` writes the figures.

Run with the project's virtualenv (the package installed)::

    .venv/bin/python benches/me_plant_bench.py [--fmus DIR] [--stop 6.796] [--rtol 1e-10] [--repeat 5]
        [--json FILE]

DIR defaults to ``$WAFER_FMU_DIST`` or ``target/test-fmus``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "python"))

import fmpy  # noqa: E402
import numpy as np  # noqa: E402

import foreign_plants as fp  # noqa: E402


def best_of(repeat: int, fn) -> tuple[float, object]:
    best, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fmus", default=os.environ.get("WAFER_FMU_DIST", str(REPO / "target/test-fmus")))
    ap.add_argument("--stop", type=float, default=6.796, help="the loop's span [s] (default: the scan)")
    ap.add_argument("--rtol", type=float, default=1e-10, help="relative tolerance of both integrators")
    ap.add_argument("--algorithm", default="PID")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--json", help="write the figures here")
    args = ap.parse_args()
    from wafer_fmu import closed_loop

    fmus = Path(args.fmus)
    controller = fmus / "WaferStageController.fmu"
    work = Path(tempfile.mkdtemp(prefix="me-plant-bench-"))
    start = {"controller.algorithm": args.algorithm}

    def baseline():
        return closed_loop(controller=controller, plant=fmus / "WaferStagePlant.fmu", start_values=start,
                           stop=args.stop)

    print("| plant | native loop [ms] | of which the plant [ms] | fmpy CVode, plant alone [ms] "
          "| ratio (loop) | ratio (plant) |")
    print("| --- | ---: | ---: | ---: | ---: | ---: |")
    figures = {"stop_s": args.stop, "rtol": args.rtol, "plants": {}}
    for plant_id in fp.PLANTS:
        me_fmu = fp.build(plant_id, "me2", work)

        def native():
            return closed_loop(controller=controller, plant=me_fmu, map=fp.MAPS[plant_id], start_values=start,
                               stop=args.stop, plant_interface="me", plant_rtol=args.rtol)

        # Alternately, so that a change of the machine's load hits both alike.
        t_native = t_base = float("inf")
        trace = None
        shares = []
        for _ in range(args.repeat):
            dt, trace = best_of(1, native)
            db = best_of(1, baseline)[0]
            t_native, t_base = min(t_native, dt), min(t_base, db)
            shares.append(dt - db)

        # The recorded input: the controller's current through the mapping, held per step.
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
        dev = float(np.max(np.abs(pos - trace["position"])))
        t_plant = float(np.median(shares))
        ratio_plant = t_fmpy / t_plant if t_plant > 0 else float("nan")
        print(f"| {plant_id} | {1e3 * t_native:.1f} | {1e3 * t_plant:.1f} | {1e3 * t_fmpy:.1f} "
              f"| {t_fmpy / t_native:.1f}x | {ratio_plant:.1f}x |")
        print(f"  (position of fmpy's run against the native trace: {dev:.2e} m)", file=sys.stderr)
        figures["plants"][plant_id] = {"native_s": t_native, "baseline_s": t_base, "plant_s": t_plant,
                                       "fmpy_s": t_fmpy, "ratio_loop": t_fmpy / t_native,
                                       "ratio_plant": ratio_plant, "position_deviation_m": dev}
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
