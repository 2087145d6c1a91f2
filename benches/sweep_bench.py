"""Throughput of the Dask sweep tool: a running cluster against one process, and where the
time goes.

1. The study (default: ``python/specs/default.toml`` with ``--noise-seeds 5`` noise seeds,
   11 x 11 x 4 x 5 = 2,420 full scans; ``--subset N`` keeps the first N runs) is run, in
   this one invocation:

   * serially (``run_study(serial=True)``: the scans in this process's FMU child, one
     after the other);
   * on a running cluster of ``--workers`` (2) single-threaded worker processes on
     loopback, reached through its scheduler address as ``--scheduler`` does
     (``run_study(scheduler=...)``: the package is uploaded, the FMU installed on the
     workers, each worker starts its FMU child). The LocalCluster's own start-up is timed
     apart and not counted.

   Both write sweep.csv as the results arrive; the two files must be equal, byte for byte.
   The sweep's overhead is everything but the FMU's own work (its doStep, timed in the FMU
   children): 1 - FMU time / (workers x execution time).
2. Per run (ANN_FSA, default parameters, 6.796 s at 1 kHz): the reused FMU instance of the
   sweep (fmi2Reset between runs) against one ``fmpy.simulate_fmu`` call per scan (the
   archive extracted once; the shared library loaded and the FMU instantiated per call).
3. The client's memory per run (the runs and their results, which it holds).

Prints a table and the cost model ``runs x per-run cost / workers + overhead``. Run from the
repository root with the project's virtualenv::

    .venv/bin/python benches/sweep_bench.py [--fmus DIR] [--spec FILE] [--noise-seeds N]
                                            [--subset N] [--workers N] [--json FILE]

DIR holds WaferStageTestbed.fmu and defaults to ``$WAFER_FMU_DIST`` or ``target/bench-fmus``.
Never asserts a timing; on a loaded machine the ratios drop (the load average is printed).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import tomllib
import tracemalloc
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "python"))

from wafer_sweep import testbed as tb  # noqa: E402
from wafer_sweep.engine import Stats, digest_of  # noqa: E402
from wafer_sweep.spec import parse_spec  # noqa: E402
from wafer_sweep.sweep import run_study  # noqa: E402


def cpu() -> str:
    try:
        for line in subprocess.run(["lscpu"], capture_output=True, text=True).stdout.splitlines():
            if line.startswith("Model name:"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown"


def load_study(spec: Path, fmu: Path, noise_seeds: int):
    with open(spec, "rb") as f:
        data = tomllib.load(f)
    if noise_seeds:
        data["noise_seeds"] = list(range(1, noise_seeds + 1))
    return parse_spec(data, fmu=fmu, path=spec)


def sweep(study, out: Path, subset: int | None, **kw) -> tuple[Stats, float, bytes]:
    """One sweep through run_study (progressive CSV included, figures not timed)."""
    import wafer_sweep.report as report

    if subset:
        runs = study.runs()[:subset]
        study.runs = lambda: runs  # the first N runs only
    stats = Stats()
    write_all = report.write_all
    report.write_all = lambda out, study, runs, results: {"csv": report.write_csv(Path(out) / "sweep.csv", study, runs,
                                                                                   results)}
    try:
        t0 = time.perf_counter()
        run_study(study, out=out, progress=False, stats=stats, **kw)
        dt = time.perf_counter() - t0
    finally:
        report.write_all = write_all
    return stats, dt, (out / "sweep.csv").read_bytes()


def per_run(fmu: Path, repeat: int) -> dict:
    """One full scan: the reused instance vs one simulate_fmu call."""
    from fmpy import simulate_fmu

    unzipdir, md, step = tb.prepare(str(fmu), digest_of(fmu.read_bytes()))
    sv = {"controller.algorithm": 4}
    stop = 6.796
    bed = tb.Testbed(unzipdir, md, step)

    def reused():
        return bed.run(0, sv, stop)

    def one_call():
        return simulate_fmu(unzipdir, model_description=md, validate=False, start_values=dict(sv), stop_time=stop,
                            output_interval=stop, output=list(tb.OUTPUTS), debug_logging=True,
                            logger=lambda *a: None)[-1]

    def one_step_call():  # simulate_fmu's fixed cost: a scan of one internal step
        return simulate_fmu(unzipdir, model_description=md, validate=False, start_values=dict(sv), stop_time=step,
                            output_interval=step, output=list(tb.OUTPUTS), debug_logging=True, logger=lambda *a: None)

    def timed(fn):
        fn()
        ts = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            fn()
            ts.append(time.perf_counter() - t0)
        return statistics.median(ts)

    before = bed.fmu_s
    t_reused = timed(reused)
    fmu_per_run = (bed.fmu_s - before) / (repeat + 1)
    t_call = timed(one_call)
    t_fixed = timed(one_step_call)
    res = reused()
    assert res["status"] == "ok" and res["rms_error"] == float(one_call()["rms_error"]), res
    bed.close()
    return {"reused_s": t_reused, "simulate_fmu_s": t_call, "simulate_fmu_fixed_s": t_fixed, "fmu_dostep_s": fmu_per_run}


def client_memory_per_run(study, n: int) -> float:
    """Bytes the client holds per run: the Run and its result."""
    tracemalloc.start()
    runs = study.runs()[:n]
    results = [dict(tb.empty_result(r.index), status="ok", rms_error=1e-6 * (1 + r.index), peak_error=2e-6,
                    current_rms=0.05, stop_time=6.796) for r in runs]
    size, _ = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    del results
    return size / n


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fmus", default=os.environ.get("WAFER_FMU_DIST", str(REPO / "target" / "bench-fmus")))
    ap.add_argument("--spec", default=str(REPO / "python" / "specs" / "default.toml"))
    ap.add_argument("--noise-seeds", type=int, default=5, help="noise seeds 1..N as one more grid dimension (0: the spec's)")
    ap.add_argument("--subset", type=int, help="only the first N runs of the study")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=10, help="timed repetitions of the per-run comparison")
    ap.add_argument("--json", help="write the figures to this file")
    a = ap.parse_args()

    fmu = Path(a.fmus) / "WaferStageTestbed.fmu"
    if not fmu.is_file():
        raise SystemExit(f"missing {fmu}: run `wafer-fmu export --out {a.fmus}`")
    study = load_study(Path(a.spec), fmu, a.noise_seeds)
    n_runs = min(a.subset or study.n_runs, study.n_runs)
    print(f"CPU: {cpu()} ({os.cpu_count()} cores); load average {os.getloadavg()[0]:.2f}; "
          f"study {a.spec} with {a.noise_seeds or 'its'} noise seeds: {n_runs} runs", flush=True)

    tmp = Path(tempfile.mkdtemp(prefix="sweep-bench-"))
    try:
        load0 = os.getloadavg()[0]
        s_stats, s_total, s_csv = sweep(load_study(Path(a.spec), fmu, a.noise_seeds), tmp / "serial", a.subset,
                                        serial=True)
        print(f"serial:   {n_runs} runs in {s_stats.wall_s:6.2f} s ({n_runs / s_stats.wall_s:.1f} runs/s), "
              f"overhead {s_stats.overhead * 100:.1f} % (load average before {load0:.2f})", flush=True)

        from dask.distributed import LocalCluster

        t0 = time.perf_counter()
        cluster = LocalCluster(n_workers=a.workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                               dashboard_address=None)
        from dask.distributed import Client

        with Client(cluster) as c:
            c.wait_for_workers(a.workers)
        t_cluster = time.perf_counter() - t0
        try:
            load = os.getloadavg()[0]
            d_stats, d_total, d_csv = sweep(load_study(Path(a.spec), fmu, a.noise_seeds), tmp / "cluster", a.subset,
                                            scheduler=cluster.scheduler_address)
        finally:
            cluster.close()
        print(f"cluster:  {n_runs} runs in {d_stats.wall_s:6.2f} s ({n_runs / d_stats.wall_s:.1f} runs/s) on "
              f"{d_stats.workers} workers, {d_stats.tasks} tasks of {d_stats.as_dict()['batch_min']}-"
              f"{d_stats.as_dict()['batch_max']} runs, overhead {d_stats.overhead * 100:.1f} % "
              f"(LocalCluster start-up {t_cluster:.2f} s, not counted; load average before {load:.2f})", flush=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    identical = s_csv == d_csv
    speedup = s_stats.wall_s / d_stats.wall_s
    pr = per_run(fmu, a.repeat)
    mem = client_memory_per_run(load_study(Path(a.spec), fmu, a.noise_seeds), min(n_runs, 2000))

    c_run = s_stats.fmu_s / s_stats.runs  # the FMU's own work per run, serially
    c_cluster = d_stats.fmu_s / d_stats.runs  # the same on the cluster (both workers busy)
    fixed = d_stats.wall_s - d_stats.runs * c_cluster / d_stats.workers  # the sweep's overhead
    share_s = s_stats.fmu_cpu_s / s_stats.fmu_s
    share_d = d_stats.fmu_cpu_s / d_stats.fmu_s
    print()
    print("| measurement | figure | target | met |")
    print("| --- | --- | --- | --- |")
    print(f"| serial, 1 process: {n_runs} runs | {s_stats.wall_s:.1f} s = {n_runs / s_stats.wall_s:.1f} runs/s "
          f"(overhead {s_stats.overhead * 100:.1f} %) | | |")
    print(f"| running cluster, {d_stats.workers} workers (`--scheduler`) | {d_stats.wall_s:.1f} s = "
          f"{n_runs / d_stats.wall_s:.1f} runs/s | | |")
    print(f"| speed-up, cluster / serial | {speedup:.2f}x | >= 1.7x | {'yes' if speedup >= 1.7 else '**no**'} |")
    print(f"| sweep.csv of the cluster == serial, byte for byte | {identical} | True | {'yes' if identical else '**no**'} |")
    print(f"| overhead of the cluster sweep: 1 - FMU time / ({d_stats.workers} x time) | {d_stats.overhead * 100:.1f} % "
          f"| < 20 % | {'yes' if d_stats.overhead < 0.2 else '**no**'} |")
    print(f"| of which starting the workers' FMU children | {d_stats.start_s / d_stats.workers:.2f} s per worker | | |")
    print(f"| LocalCluster start-up ({a.workers} workers), not counted above | {t_cluster:.2f} s | | |")
    print(f"| per run: FMU doStep (the FMU's own work) | {c_run * 1e3:.2f} ms serially, {c_cluster * 1e3:.2f} ms on the "
          f"cluster, {pr['fmu_dostep_s'] * 1e3:.2f} ms (ANN_FSA alone) | | |")
    print(f"| CPU the FMU children got while in doStep (1.0 = a whole core each) | serial {share_s:.2f}, "
          f"cluster {share_d:.2f} | | |")
    print(f"| per run: reused instance / one simulate_fmu call | {pr['reused_s'] * 1e3:.2f} ms / "
          f"{pr['simulate_fmu_s'] * 1e3:.2f} ms (simulate_fmu's fixed cost {pr['simulate_fmu_fixed_s'] * 1e3:.2f} ms) | | |")
    print(f"| client memory per run (run + result) | {mem / 1024:.2f} KiB | | |")
    print()
    print(f"cost model: time = runs x per-run cost / workers + overhead; measured here: per-run cost "
          f"{c_run * 1e3:.1f} ms serially ({c_cluster * 1e3:.1f} ms with {d_stats.workers} busy workers), overhead "
          f"{fixed:.2f} s = {fixed / d_stats.wall_s * 100:.1f} % of this sweep "
          f"({d_stats.runs} x {c_cluster * 1e3:.1f} ms / {d_stats.workers} + {fixed:.2f} s = {d_stats.wall_s:.1f} s)")
    per_task = fixed / max(1, d_stats.tasks)
    for workers in (2, 16, 64, 256):
        t = 1e6 * c_run / workers
        print(f"  1e6 runs on {workers:>3} workers: {t / 3600:7.2f} h ({t:9.0f} s) of FMU work per worker, "
              f"+ about {per_task * 1e6 * c_run / 1.0 / workers:.0f} s of task overhead at {per_task * 1e3:.0f} ms "
              f"per 1-s task; client memory about {1e6 * mem / 2**30:.1f} GiB")
    if a.json:
        Path(a.json).write_text(json.dumps({
            "runs": n_runs, "serial": s_stats.as_dict(), "cluster": d_stats.as_dict(), "cluster_startup_s": t_cluster,
            "speedup": speedup, "identical": identical, "per_run": pr, "client_bytes_per_run": mem, "cpu": cpu(),
        }, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
