"""Command line: ``python -m wafer_sweep.sweep --spec FILE.toml [options]``.

From the repository root (after ``cargo run --release -- export``, which writes
``dist/WaferStageTestbed.fmu``)::

    PYTHONPATH=python .venv/bin/python -m wafer_sweep.sweep --spec python/specs/default.toml

Options: ``--scheduler ADDRESS`` (an existing Dask cluster, e.g. tcp://host:8786; this
package is uploaded to its workers, the FMU is installed on them), ``--workers N`` (the size
of the default LocalCluster; default one per core), ``--serial`` (in this process, no Dask),
``--out DIR`` (default ``results``), ``--fmu PATH`` (overrides the spec's archive),
``--chunk N`` (runs per Dask task; default: sized from the measured cost of a run),
``--run-timeout S`` (time limit of one run; default the spec's ``run_timeout``, else 300 s),
``--resume`` (continue the interrupted sweep whose ``sweep.csv`` is in ``--out``),
``--check`` (validate the spec and print the runs' count, run nothing), ``--quiet`` (no
progress line).

``sweep.csv`` is written as the results arrive (the header and the first runs, in run
order), so an interrupted sweep (Ctrl-C, SIGTERM, a killed process) keeps its finished runs
and ``--resume`` runs only the others, to the same final file.

Exit status: 0 when the sweep ran (diverged and failed runs are results, in the CSV);
2 when the spec or the options are invalid, or ``--resume`` finds no file or one of another
study (the message names the key, the row or the column and what was expected; nothing is
written); 130 when interrupted.
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys
import time
from contextlib import nullcontext
from pathlib import Path

from .spec import SpecError, Study, load_spec


def process_age() -> float | None:
    """Seconds since this process started (Linux: /proc), None where unknown."""
    try:
        with open("/proc/self/stat") as f:
            start_ticks = int(f.read().rsplit(")", 1)[1].split()[19])
        with open("/proc/uptime") as f:
            uptime = float(f.read().split()[0])
        return max(0.0, uptime - start_ticks / os.sysconf("SC_CLK_TCK"))
    except (OSError, ValueError, IndexError):
        return None


def _interrupt(signum, frame):
    raise KeyboardInterrupt()


def describe(study: Study) -> str:
    n = len(study.controllers)
    dims = [f"{n} controller{'s' if n > 1 else ''}"]
    dims += [f"{d.name} ({len(d.values)})" for d in study.grid]
    if isinstance(study.noise_seeds, list):
        dims.append(f"noise seeds ({len(study.noise_seeds)})")
    if study.samples > 1 or study.random:
        dims.append(f"{study.samples} samples")
    stop = study.stop_time if isinstance(study.stop_time, str) else f"{study.stop_time:g} s"
    return f"{study.n_runs} runs = {' x '.join(dims)}; stop time {stop}; {study.what()}"


def run_study(spec, out: str | Path | None = "results", scheduler: str | None = None, workers: int | None = None,
              serial: bool = False, client=None, fmu=None, chunk: int | None = None, progress: bool = True,
              resume: bool = False, run_timeout: float | None = None, stats=None):
    """Runs a study (a spec path or a Study); writes the CSV (as the results arrive) and
    the figures to `out` (None: nothing written). `resume` continues from the sweep.csv in
    `out`: its runs are kept, the others run (ResumeError when it belongs to another study;
    nothing is written then). `run_timeout` (s) overrides the spec's time limit per run;
    `stats` (an engine.Stats) is filled. Returns (study, runs, results, paths)."""
    from .report import CsvWriter, ResumeError, preload_figures, read_partial, rows

    if out is not None and serial:
        preload_figures()  # matplotlib is imported while the runs go on
    study = spec if isinstance(spec, Study) else load_spec(spec, fmu=fmu)
    runs = study.runs()
    prior, writer = [], None
    if out is not None:
        csv_path = Path(out) / "sweep.csv"
        if resume:
            step = float(study.vars["step"].start) if "step" in study.vars else 1e-3  # a loop study's h: 1 ms
            prior, size = read_partial(csv_path, study, runs, step)
            with open(csv_path, "r+b") as f:  # a row cut off by the interruption goes
                f.truncate(size)
        writer = CsvWriter(csv_path, study, runs, done=len(prior))
    elif resume:
        raise ResumeError("--resume needs the output directory of the interrupted sweep")
    todo = runs[len(prior):]
    if resume and progress:
        print(f"resuming: {len(prior)} of {len(runs)} runs already in {csv_path}, {len(todo)} to run", file=sys.stderr,
              flush=True)
    sink = writer.add if writer is not None else None
    drawn = {}  # the figures drawn on the cluster's workers

    def draw(client, new):
        # On the cluster, while it is connected: each figure on its own worker, at once.
        from .engine import draw_figures

        with stats.phase("figures") if stats is not None else nullcontext():
            drawn.update(draw_figures(client, study, rows(study, runs, prior + new)))
        if stats is not None:
            stats.figures_on_workers = list(drawn)
    try:
        if not todo:
            results = []
        elif serial:
            from .engine import run_serial

            results = run_serial(study, todo, progress=progress, run_timeout=run_timeout, sink=sink, stats=stats)
        else:
            from .engine import run_dask

            results = run_dask(study, client=client, scheduler=scheduler, workers=workers, runs=todo, chunk=chunk,
                               progress=progress, run_timeout=run_timeout, sink=sink, stats=stats,
                               after=draw if out is not None else None)
    finally:
        if writer is not None:
            writer.close()
    results = prior + results
    paths = {}
    if out is not None:
        from .report import write_all

        paths = write_all(out, study, runs, results, stats=stats, drawn=drawn)
        writer.close(complete=True)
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
    p.add_argument("--resume", action="store_true",
                   help="continue the interrupted sweep whose sweep.csv is in --out (its runs are kept)")
    p.add_argument("--run-timeout", type=float, metavar="S",
                   help="time limit of one run in seconds (default: the spec's run_timeout, else 300)")
    a = p.parse_args(argv)
    if a.workers is not None and a.workers < 1:
        p.error("--workers must be >= 1")
    if a.chunk is not None and a.chunk < 1:
        p.error("--chunk must be >= 1")
    if a.serial and a.scheduler:
        p.error("--serial and --scheduler exclude each other")
    if a.run_timeout is not None and not (math.isfinite(a.run_timeout) and a.run_timeout > 0):
        p.error(f"--run-timeout {a.run_timeout:g}: expected a number of seconds > 0")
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
    from .engine import Stats
    from .report import ResumeError

    # A polite kill (SIGTERM) ends like Ctrl-C: the cluster is closed, sweep.csv keeps every row.
    signal.signal(signal.SIGTERM, _interrupt)
    stats = Stats()
    age = process_age()
    if age is not None:
        stats.phases["start-up"] = age  # the interpreter, the imports, reading the spec
    t0 = time.perf_counter()
    try:
        study, runs, results, paths = run_study(study, out=a.out, scheduler=a.scheduler, workers=a.workers,
                                                serial=a.serial, chunk=a.chunk, progress=not a.quiet, resume=a.resume,
                                                run_timeout=a.run_timeout, stats=stats)
    except ResumeError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"\ninterrupted: the finished runs are in {Path(a.out) / 'sweep.csv'}; continue with --resume",
              file=sys.stderr, flush=True)
        return 130
    dt = time.perf_counter() - t0
    print(f"{len(runs)} runs in {dt:.1f} s ({len(runs) / dt:.1f} runs/s, including start-up and figures)")
    if stats.runs:
        print(f"{stats.runs} runs executed in {stats.wall_s:.1f} s on {stats.workers} worker thread"
              f"{'s' if stats.workers > 1 else ''}, {stats.tasks} task{'s' if stats.tasks > 1 else ''}; "
              f"{stats.fmu_s / stats.runs * 1e3:.1f} ms per run in the FMU; overhead {stats.overhead * 100:.1f} %")
    if stats.package_sent is not None:
        print("package wafer_sweep: " + ("sent to the workers" if stats.package_sent else
                                          "this version already on the workers (not sent)"))
    if stats.archive:
        print(f"FMU archive {stats.archive[:16]} (SHA-256): already extracted on {stats.reused_on} of "
              f"{stats.cluster_workers} workers, {stats.children_kept} FMU children of it running; "
              f"{stats.starts} started")
    if stats.figures_on_workers:
        print(f"figures drawn on the cluster's workers: {', '.join(stats.figures_on_workers)}")
    if stats.phases:
        print("fixed costs: " + ", ".join(f"{k} {v:.2f} s" for k, v in stats.phases.items())
              + (f", starting {stats.starts} FMU children {stats.start_s:.2f} s" if stats.runs else ""))
    for key in ("csv", "hist", "heatmap", "summary", "report"):
        if key in paths:
            print(f"wrote {paths[key]}")
    if "summary" in paths:
        print()
        print(Path(paths["summary"]).read_text(), end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
