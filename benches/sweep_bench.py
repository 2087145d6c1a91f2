"""Throughput of the Dask sweep tool: a running cluster against one process, and where the
time goes.

1. The study (default: ``python/specs/default.toml`` with ``--noise-seeds 5`` noise seeds,
   11 x 11 x 4 x 5 = 2,420 full scans; ``--subset N`` keeps the first N runs) is run, in
   this one invocation, both
   * serially (``run_serial``: the scans in this process's FMU child, one after the other),
   * and on a running cluster of ``--workers`` (2) single-threaded worker processes on
     loopback, through a client connected to its scheduler address as ``--scheduler``
     does (``run_dask``: the package uploaded, the FMU installed on the workers, each
     worker starting its FMU child). The LocalCluster's start-up is timed apart and not
     counted,
   in ``--blocks`` (4) blocks of runs, alternating S C C S S C C S, so that other load on
   the machine falls on both sides alike. Each side writes its sweep.csv as results arrive
   (as the command line does); the two files must be equal, byte for byte. The sweep's
   overhead is everything but the FMU's own work (its doStep, timed in the FMU children):
   1 - FMU time / (workers x execution time); the CPU time the children got in doStep
   shows how much of the machine the sweep had.
2. Per run (ANN_FSA, default parameters, 6.796 s at 1 kHz): the reused FMU instance of the
   sweep (fmi2Reset between runs) against one ``fmpy.simulate_fmu`` call per scan (the
   archive extracted once; the shared library loaded and the FMU instantiated per call).
   Also the fmpy ``FMU2Slave`` Jacobi master of the test suite over ScanTrajectory +
   WaferStageController + WaferStagePlant (``tests/python/conftest.py`` ``jacobi_loop``,
   the same loop with one fmpy call per component and 1 ms step) against the testbed.
3. The client's memory per run (the runs and their results, which it holds).

Prints a table and the cost model ``runs x per-run cost / workers + overhead``. Run from the
repository root with the project's virtualenv::

    .venv/bin/python benches/sweep_bench.py [--fmus DIR] [--spec FILE] [--noise-seeds N]
                                            [--subset N] [--workers N] [--blocks N] [--json FILE]

DIR holds the four archives and defaults to ``$WAFER_FMU_DIST`` or ``target/bench-fmus``.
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
sys.path.insert(0, str(REPO / "tests" / "python"))
sys.path.insert(0, str(REPO / "python"))

from wafer_sweep import testbed as tb  # noqa: E402
from wafer_sweep.engine import Stats, digest_of  # noqa: E402
from wafer_sweep.spec import parse_spec  # noqa: E402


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


def add(total: Stats, part: Stats) -> None:
    for k in ("runs", "tasks", "fmu_s", "fmu_cpu_s", "task_s", "start_s", "wall_s"):
        setattr(total, k, getattr(total, k) + getattr(part, k))
    total.workers = max(total.workers, part.workers)
    total.batch_sizes += part.batch_sizes


def throughput(study, runs, scheduler: str, blocks: int, tmp: Path) -> dict:
    """The runs serially and on the cluster, in blocks: S C C S S C C S ... (the two sides
    alternate, so that other load on the machine falls on both alike). Each side writes its
    own sweep.csv as results arrive (CsvWriter, as run_study does); one FMU child serves every
    serial block, one client connected to the scheduler every cluster block."""
    from dask.distributed import Client

    from wafer_sweep.engine import run_dask, run_serial, serial_runner
    from wafer_sweep.report import CsvWriter

    size = -(-len(runs) // blocks)
    parts = [runs[i:i + size] for i in range(0, len(runs), size)]
    writers = {"serial": CsvWriter(tmp / "serial" / "sweep.csv", study, runs),
               "cluster": CsvWriter(tmp / "cluster" / "sweep.csv", study, runs)}
    totals = {"serial": Stats(), "cluster": Stats()}
    loads = []
    t0 = time.perf_counter()
    client = Client(scheduler)
    t_connect = time.perf_counter() - t0
    runner = serial_runner(study)
    try:
        for k, part in enumerate(parts):
            for side in (("serial", "cluster") if k % 2 == 0 else ("cluster", "serial")):
                loads.append(os.getloadavg()[0])
                st = Stats()
                if side == "serial":
                    run_serial(study, part, progress=False, sink=writers[side].add, stats=st, runner=runner)
                else:  # as --scheduler does: the package uploaded (once), the FMU installed on the workers
                    run_dask(study, client=client, runs=part, progress=False, upload=k == 0, sink=writers[side].add,
                             stats=st)
                add(totals[side], st)
                print(f"  block {k + 1}/{len(parts)} {side:>7}: {len(part)} runs in {st.wall_s:6.2f} s "
                      f"(CPU share of the FMU children {st.fmu_cpu_s / max(st.fmu_s, 1e-9):.2f})", flush=True)
    finally:
        runner.close()
        client.close()
        for w in writers.values():
            w.close()
    csvs = {side: (tmp / side / "sweep.csv").read_bytes() for side in writers}
    return {"serial": totals["serial"], "cluster": totals["cluster"], "connect_s": t_connect,
            "identical": csvs["serial"] == csvs["cluster"], "csv_bytes": len(csvs["serial"]),
            "load_min": min(loads), "load_max": max(loads)}


def per_run(fmu: Path, repeat: int) -> dict:
    """One full scan: the reused instance vs one simulate_fmu call vs the fmpy 3-FMU loop."""
    from fmpy import simulate_fmu

    from conftest import MODELS, jacobi_loop, rms

    fmus = {m: fmu.parent / f"{m}.fmu" for m in MODELS}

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

    def timed(*fns):
        """Median time of each function, the functions alternating (robust to other load)."""
        for fn in fns:
            fn()
        ts = [[] for _ in fns]
        for _ in range(repeat):
            for t, fn in zip(ts, fns):
                t0 = time.perf_counter()
                fn()
                t.append(time.perf_counter() - t0)
        return [statistics.median(t) for t in ts]

    loop = {}

    def three_fmus():  # ANN_FSA is the archives' default controller
        loop["trace"] = jacobi_loop(fmus, stop=stop)

    before = bed.fmu_s
    t_reused, t_call, t_fixed, t_loop = timed(reused, one_call, one_step_call, three_fmus)
    fmu_per_run = (bed.fmu_s - before) / (repeat + 1)
    res = reused()
    assert res["status"] == "ok" and res["rms_error"] == float(one_call()["rms_error"]), res
    bed.close()
    return {"reused_s": t_reused, "simulate_fmu_s": t_call, "simulate_fmu_fixed_s": t_fixed, "fmu_dostep_s": fmu_per_run,
            "fmpy_loop_s": t_loop, "testbed_rms_m": res["rms_error"], "fmpy_loop_rms_m": rms(loop["trace"]["error"])}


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
    ap.add_argument("--blocks", type=int, default=4, help="alternating serial / cluster blocks (S C C S ...)")
    ap.add_argument("--repeat", type=int, default=10, help="timed repetitions of the per-run comparison")
    ap.add_argument("--json", help="write the figures to this file")
    a = ap.parse_args()

    fmu = Path(a.fmus) / "WaferStageTestbed.fmu"
    missing = [str(p) for p in (Path(a.fmus) / f"{m}.fmu" for m in
                                ("WaferStageTestbed", "ScanTrajectory", "WaferStageController", "WaferStagePlant"))
               if not p.is_file()]
    if missing:
        raise SystemExit(f"missing {missing}: run `wafer-fmu export --out {a.fmus}`")
    study = load_study(Path(a.spec), fmu, a.noise_seeds)
    n_runs = min(a.subset or study.n_runs, study.n_runs)
    print(f"CPU: {cpu()} ({os.cpu_count()} cores); load average {os.getloadavg()[0]:.2f}; "
          f"study {a.spec} with {a.noise_seeds or 'its'} noise seeds: {n_runs} runs", flush=True)

    runs = study.runs()[:n_runs]
    tmp = Path(tempfile.mkdtemp(prefix="sweep-bench-"))
    try:
        from dask.distributed import LocalCluster

        t0 = time.perf_counter()
        cluster = LocalCluster(n_workers=a.workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                               dashboard_address=None)
        from dask.distributed import Client

        with Client(cluster) as c:
            c.wait_for_workers(a.workers)
        t_cluster = time.perf_counter() - t0
        try:
            tp = throughput(study, runs, cluster.scheduler_address, a.blocks, tmp)
        finally:
            cluster.close()
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    s_stats, d_stats, identical = tp["serial"], tp["cluster"], tp["identical"]
    print(f"serial:   {n_runs} runs in {s_stats.wall_s:6.2f} s ({n_runs / s_stats.wall_s:.1f} runs/s), "
          f"overhead {s_stats.overhead * 100:.1f} %", flush=True)
    print(f"cluster:  {n_runs} runs in {d_stats.wall_s:6.2f} s ({n_runs / d_stats.wall_s:.1f} runs/s) on "
          f"{d_stats.workers} workers, {d_stats.tasks} tasks of {min(d_stats.batch_sizes)}-{max(d_stats.batch_sizes)} "
          f"runs, overhead {d_stats.overhead * 100:.1f} % (LocalCluster start-up {t_cluster:.2f} s and client connection "
          f"{tp['connect_s']:.2f} s not counted; load average {tp['load_min']:.2f}-{tp['load_max']:.2f})", flush=True)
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
    print(f"| per run: fmpy FMU2Slave 3-FMU loop / testbed FMU (reused instance) | {pr['fmpy_loop_s'] * 1e3:.1f} ms / "
          f"{pr['reused_s'] * 1e3:.1f} ms = {pr['fmpy_loop_s'] / pr['reused_s']:.1f}x (RMS error "
          f"{pr['fmpy_loop_rms_m'] * 1e6:.4f} / {pr['testbed_rms_m'] * 1e6:.4f} um) | >= 100x | "
          f"{'yes' if pr['fmpy_loop_s'] / pr['reused_s'] >= 100 else '**no**'} |")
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
            "runs": n_runs, "blocks": a.blocks, "serial": s_stats.as_dict(), "cluster": d_stats.as_dict(), "cluster_startup_s": t_cluster,
            "speedup": speedup, "identical": identical, "per_run": pr, "client_bytes_per_run": mem, "cpu": cpu(),
        }, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
