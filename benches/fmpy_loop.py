"""Timed fmpy loops over the exported archives: the same full scan as the native closed loop.

* ``fmpy``: the hand-written fmpy ``FMU2Slave`` Jacobi master of the Python tests
  (``tests/python/conftest.py`` ``jacobi_loop``, the native master's exact scheme) over
  ScanTrajectory + WaferStageController + WaferStagePlant, default start values (ANN_FSA,
  the full plant), 6.796 s at 1 kHz.
* ``fmpy_pythonfmu_plant``: the same loop with the plant replaced by the pythonfmu-built
  linear plant of ``tests/python/test_pythonfmu_plant.py`` (built here, once).

Each loop runs once untimed (fmpy extracts the archives then), then ``--repeat`` times
timed; the time of a scan includes instantiation, initialization and termination, as the
native ``closed_loop/native_scan`` bench does.

Run with the project's virtualenv::

    .venv/bin/python benches/fmpy_loop.py [--fmus DIR] [--repeat N] [--json FILE]

DIR defaults to ``$WAFER_FMU_DIST`` or ``target/bench-fmus`` (``benches/run.sh`` exports
the archives there).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "python"))

from conftest import MODELS, jacobi_loop, rms, tool  # noqa: E402
from test_pythonfmu_plant import PLANT_SOURCE  # noqa: E402


def build_python_plant(workdir: Path) -> Path:
    """Builds the pythonfmu plant of the test suite; returns the archive."""
    (workdir / "plant.py").write_text(PLANT_SOURCE)
    out = workdir / "out"
    p = subprocess.run(
        [tool("pythonfmu"), "build", "-f", "plant.py", "-d", str(out), "--no-external-tool"],
        cwd=workdir, capture_output=True, text=True, timeout=300,
    )
    if p.returncode != 0:
        raise SystemExit(f"pythonfmu build failed:\n{p.stdout}\n{p.stderr}")
    fmu = out / "PythonPlant.fmu"
    if not fmu.is_file():
        raise SystemExit(f"pythonfmu wrote no {fmu}")
    return fmu


def timed(label: str, repeat: int, run) -> dict:
    """One untimed run, then `repeat` timed ones: {label, times, min, median, steps, rms}."""
    result = run()
    steps = len(result["time"]) - 1
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = run()
        times.append(time.perf_counter() - t0)
    out = {
        "label": label,
        "times_s": times,
        "min_s": min(times),
        "median_s": statistics.median(times),
        "steps": steps,
        "rms_error_m": rms(result["error"]),
    }
    print(
        f"{label:<22} {out['median_s'] * 1e3:9.1f} ms per scan (median of {repeat}, min "
        f"{out['min_s'] * 1e3:.1f} ms), {out['median_s'] / steps * 1e6:7.2f} us per step, "
        f"{steps} steps, RMS error {out['rms_error_m'] * 1e6:.4f} um",
        flush=True,
    )
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    default_dir = os.environ.get("WAFER_FMU_DIST", str(REPO / "target" / "bench-fmus"))
    ap.add_argument("--fmus", type=Path, default=Path(default_dir), help="folder with the three archives")
    ap.add_argument("--repeat", type=int, default=5, help="timed scans per loop (fmpy)")
    ap.add_argument("--repeat-pythonfmu", type=int, default=3, help="timed scans with the pythonfmu plant")
    ap.add_argument("--json", type=Path, help="write the figures to this file")
    args = ap.parse_args()

    fmus = {m: args.fmus / f"{m}.fmu" for m in MODELS}
    missing = [str(p) for p in fmus.values() if not p.is_file()]
    if missing:
        raise SystemExit(f"missing archives: {missing} (export them: wafer-fmu export --out {args.fmus})")

    results = {"fmpy": timed("fmpy", args.repeat, lambda: jacobi_loop(fmus))}
    with tempfile.TemporaryDirectory(prefix="wafer-fmu-bench-pythonfmu-") as d:
        plant = build_python_plant(Path(d))
        results["fmpy_pythonfmu_plant"] = timed(
            "fmpy + pythonfmu plant", args.repeat_pythonfmu, lambda: jacobi_loop(fmus, plant_fmu=plant)
        )
    if args.json:
        args.json.write_text(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
