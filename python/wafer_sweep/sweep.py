"""Command line: ``python -m wafer_sweep.sweep --spec FILE.toml [options]``.

From the repository root (after ``cargo run --release -- export``, which writes
``dist/WaferStageTestbed.fmu``)::

    PYTHONPATH=python .venv/bin/python -m wafer_sweep.sweep --spec python/specs/default.toml

Options: ``--scheduler ADDRESS`` (an existing Dask cluster, e.g. tcp://host:8786; this
package is uploaded to its workers, the FMU is scattered to them), ``--workers N`` (the size
of the default LocalCluster; default one per core), ``--serial`` (in this process, no Dask),
``--out DIR`` (default ``results``), ``--fmu PATH`` (overrides the spec's archive),
``--chunk N`` (runs per Dask task), ``--check`` (validate the spec and print the runs'
count, run nothing), ``--quiet`` (no progress line).

Exit status: 0 when the sweep ran (diverged and failed runs are results, in the CSV);
2 when the spec is invalid (the message names the key and the valid choices).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from .spec import SpecError, Study, load_spec


def describe(study: Study) -> str:
    n = len(study.controllers)
    dims = [f"{n} controller{'s' if n > 1 else ''}"]
    dims += [f"{d.name} ({len(d.values)})" for d in study.grid]
    if isinstance(study.noise_seeds, list):
        dims.append(f"noise seeds ({len(study.noise_seeds)})")
    if study.samples > 1 or study.random:
        dims.append(f"{study.samples} samples")
    stop = study.stop_time if isinstance(study.stop_time, str) else f"{study.stop_time:g} s"
    return f"{study.n_runs} runs = {' x '.join(dims)}; stop time {stop}; FMU {study.fmu}"


def run_study(spec, out: str | Path | None = "results", scheduler: str | None = None, workers: int | None = None,
              serial: bool = False, client=None, fmu=None, chunk: int | None = None, progress: bool = True):
    """Runs a study (a spec path or a Study); writes the CSV and figures to `out` (None:
    nothing written). Returns (study, runs, results, paths)."""
    study = spec if isinstance(spec, Study) else load_spec(spec, fmu=fmu)
    runs = study.runs()
    if serial:
        from .engine import run_serial

        results = run_serial(study, runs, progress=progress)
    else:
        from .engine import run_dask

        results = run_dask(study, client=client, scheduler=scheduler, workers=workers, runs=runs, chunk=chunk, progress=progress)
    paths = {}
    if out is not None:
        from .report import write_all

        paths = write_all(out, study, runs, results)
    return study, runs, results, paths


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m wafer_sweep.sweep", description=__doc__.split("\n\n")[0])
    p.add_argument("--spec", required=True, help="the study (TOML)")
    p.add_argument("--scheduler", help="address of an existing Dask scheduler (default: a new LocalCluster)")
    p.add_argument("--workers", type=int, help="worker processes of the LocalCluster (default: one per core)")
    p.add_argument("--serial", action="store_true", help="run in this process, without Dask")
    p.add_argument("--out", default="results", help="output directory (default: results)")
    p.add_argument("--fmu", help="the testbed archive (overrides the spec's fmu)")
    p.add_argument("--chunk", type=int, help="runs per Dask task (default: automatic)")
    p.add_argument("--check", action="store_true", help="validate the spec, print the runs' count, run nothing")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    a = p.parse_args(argv)
    if a.workers is not None and a.workers < 1:
        p.error("--workers must be >= 1")
    if a.chunk is not None and a.chunk < 1:
        p.error("--chunk must be >= 1")
    if a.serial and a.scheduler:
        p.error("--serial and --scheduler exclude each other")
    try:
        study = load_spec(a.spec, fmu=a.fmu)
    except SpecError as e:
        print(f"error: {a.spec}: {e}", file=sys.stderr)
        return 2
    print(f"{a.spec}: {describe(study)}", flush=True)
    if a.check:
        return 0
    where = "in this process" if a.serial else (f"on {a.scheduler}" if a.scheduler else
                                                 f"on a LocalCluster with {a.workers or os.cpu_count()} worker processes")
    print(f"running {where}", flush=True)
    t0 = time.perf_counter()
    study, runs, results, paths = run_study(study, out=a.out, scheduler=a.scheduler, workers=a.workers, serial=a.serial,
                                            chunk=a.chunk, progress=not a.quiet)
    dt = time.perf_counter() - t0
    print(f"{len(runs)} runs in {dt:.1f} s ({len(runs) / dt:.1f} runs/s, including start-up and figures)")
    for key in ("csv", "hist", "heatmap", "summary"):
        if key in paths:
            print(f"wrote {paths[key]}")
    if "summary" in paths:
        print()
        print(Path(paths["summary"]).read_text(), end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
