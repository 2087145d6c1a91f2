"""``closed_loop()`` of the installed package against ``wafer-fmu simulate``, per full scan.

Both run the same native master over the same archives (ScanTrajectory +
WaferStageController + WaferStagePlant, default start values: ANN_FSA, the full plant,
6.796 s at 1 kHz), each time from the archives: the command as a process (start, loading
the archives, the loop, the CSV), ``closed_loop()`` in this process (loading the archives,
the loop, the numpy arrays). ``fmpy_loop()`` is the same loop written on fmpy. Each runs once
untimed, then ``--repeat`` times in alternating rounds (other load shifts both alike).

    .venv/bin/python benches/closed_loop_py.py --wafer-fmu target/release/wafer-fmu [--repeat N] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import wafer_fmu


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--wafer-fmu", required=True, help="the Rust command")
    p.add_argument("--repeat", type=int, default=15)
    p.add_argument("--json", type=Path)
    args = p.parse_args()
    a = wafer_fmu.archives(2)
    ctrl, plant = a["WaferStageController"], a["WaferStagePlant"]
    tmp = Path(tempfile.mkdtemp(prefix="closed-loop-bench-"))
    cmd = [args.wafer_fmu, "simulate", "--fmus", str(ctrl.parent), "--plant", str(plant), "--csv", str(tmp / "t.csv")]

    def cli():
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)

    def native():
        wafer_fmu.closed_loop(controller=ctrl, plant=plant)

    def fmpy():
        wafer_fmu.fmpy_loop(controller=ctrl, plant=plant)

    sides = {"cli": cli, "closed_loop": native, "fmpy_loop": fmpy}
    times: dict[str, list[float]] = {k: [] for k in sides}
    for f in sides.values():
        f()
    for _ in range(args.repeat):
        for k, f in sides.items():
            t0 = time.perf_counter()
            f()
            times[k].append(time.perf_counter() - t0)
    ratios = [n / c for n, c in zip(times["closed_loop"], times["cli"])]
    result = {k: {"median_s": statistics.median(v), "min_s": min(v), "times": v} for k, v in times.items()}
    result["ratio_closed_loop_cli"] = statistics.median(ratios)
    result["steps"] = 6796
    for k in sides:
        print(f"{k:12s} median {result[k]['median_s'] * 1e3:8.2f} ms  min {result[k]['min_s'] * 1e3:8.2f} ms")
    print(f"closed_loop / cli: {result['ratio_closed_loop_cli']:.3f}x (median of the paired ratios)")
    if args.json:
        args.json.write_text(json.dumps(result, indent=1))
    for f in tmp.iterdir():
        os.remove(f)
    tmp.rmdir()


if __name__ == "__main__":
    main()
