"""Throughput of the Dask sweep tool, and the testbed FMU against the fmpy three-FMU loop.

1. Runs per second of a study (default: ``python/specs/default.toml``, 484 full scans, or
   its first ``--subset N`` runs): serial in one process (``wafer_sweep.engine.run_serial``)
   vs a LocalCluster with ``--workers`` (2) single-threaded worker processes
   (``run_dask``). The cluster's start-up and each worker's one-off FMU extraction are timed
   apart (a warm-up sweep); both modes must give the same results.
2. Time per run of one full scan (ANN_FSA, default parameters, 6.796 s at 1 kHz): the testbed
   FMU through one ``fmpy.simulate_fmu`` call (the sweep's task, archive extracted once) vs
   the fmpy ``FMU2Slave`` Jacobi master over ScanTrajectory + WaferStageController +
   WaferStagePlant of the test suite (``tests/python/conftest.py`` ``jacobi_loop``), with
   the RMS error of both (they compute the same loop).

Prints the ratios. Run from the repository root with the project's virtualenv::

    .venv/bin/python benches/sweep_bench.py [--fmus DIR] [--spec FILE] [--subset N]
                                            [--workers N] [--repeat N] [--json FILE]

DIR (the four archives) defaults to ``$WAFER_FMU_DIST`` or ``target/bench-fmus``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "python"))
sys.path.insert(0, str(REPO / "python"))

from conftest import MODELS, jacobi_loop, rms  # noqa: E402
from wafer_sweep import worker  # noqa: E402
from wafer_sweep.engine import digest_of, run_dask, run_serial  # noqa: E402
from wafer_sweep.spec import Run, load_spec  # noqa: E402


def cpu() -> str:
    try:
        for line in subprocess.run(["lscpu"], capture_output=True, text=True).stdout.splitlines():
            if line.startswith("Model name:"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown"


def throughput(study, runs, workers: int) -> dict:
    from dask.distributed import Client, LocalCluster

    t0 = time.perf_counter()
    serial = run_serial(study, runs[:1], progress=False)  # extraction, untimed
    t0 = time.perf_counter()
    serial = run_serial(study, runs, progress=False)
    t_serial = time.perf_counter() - t0
    print(f"serial, 1 process:          {len(runs)} runs in {t_serial:6.2f} s = {len(runs) / t_serial:6.1f} runs/s", flush=True)

    t0 = time.perf_counter()
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            Client(cluster) as client:
        client.wait_for_workers(workers)
        t_start = time.perf_counter() - t0
        t0 = time.perf_counter()
        run_dask(study, client=client, runs=runs[: 4 * workers], chunk=1, progress=False)  # every worker extracts
        t_warm = time.perf_counter() - t0
        t0 = time.perf_counter()
        dist = run_dask(study, client=client, runs=runs, progress=False)
        t_dask = time.perf_counter() - t0
    same = dist == serial
    print(f"LocalCluster, {workers} workers:   {len(runs)} runs in {t_dask:6.2f} s = {len(runs) / t_dask:6.1f} runs/s "
          f"(start-up {t_start:.2f} s, warm-up {t_warm:.2f} s, results identical to serial: {same})", flush=True)
    total = t_start + t_warm + t_dask
    return {
        "runs": len(runs),
        "serial_s": t_serial,
        "serial_runs_per_s": len(runs) / t_serial,
        "dask_s": t_dask,
        "dask_runs_per_s": len(runs) / t_dask,
        "dask_startup_s": t_start,
        "dask_warmup_s": t_warm,
        "dask_cold_runs_per_s": len(runs) / total,
        "speedup": t_serial / t_dask,
        "speedup_cold": t_serial / total,
        "identical": same,
    }


def per_run(fmus: dict, testbed: Path, repeat: int, controller: dict | None = None, plant: dict | None = None,
            label: str = "") -> dict:
    """One full scan, testbed vs fmpy loop; `controller`/`plant` override the archives'
    defaults (ANN_FSA, the full plant) in both."""
    data = testbed.read_bytes()
    unzipdir, md, step = worker.prepare(str(testbed), digest_of(data))
    stop = 6.796
    sv = {f"controller.{k}": v for k, v in (controller or {}).items()}
    sv.update({f"plant.{k}": v for k, v in (plant or {}).items()})
    if "controller.algorithm" in sv:
        sv["controller.algorithm"] = ("PID", "SMC", "FOSTA", "ANN_FSA").index(sv["controller.algorithm"]) + 1
    run = Run(0, label, {}, {}, 1, sv, stop)
    empty = Run(0, label, {}, {}, 1, sv, step)  # one internal step: simulate_fmu's fixed cost

    def timed(fn, n):
        fn()
        ts = []
        for _ in range(n):
            t0 = time.perf_counter()
            out = fn()
            ts.append(time.perf_counter() - t0)
        return statistics.median(ts), min(ts), out

    tb, tb_min, res = timed(lambda: worker.run_one(run, unzipdir, md, step), max(repeat, 10))
    t0, _, _ = timed(lambda: worker.run_one(empty, unzipdir, md, step), max(repeat, 10))
    assert res["status"] == "ok", res
    jl, jl_min, trace = timed(lambda: jacobi_loop(fmus, controller=controller, plant=plant, stop=stop), repeat)
    e_rms = rms(trace["error"])
    print(f"[{label}] testbed FMU, one simulate_fmu call: {tb * 1e3:8.2f} ms per run (min {tb_min * 1e3:.2f}; fixed cost of "
          f"a call {t0 * 1e3:.2f} ms), RMS error {res['rms_error'] * 1e6:.6f} um", flush=True)
    print(f"[{label}] fmpy FMU2Slave loop over 3 FMUs:    {jl * 1e3:8.2f} ms per run (min {jl_min * 1e3:.2f}), "
          f"RMS error {e_rms * 1e6:.6f} um", flush=True)
    return {
        "testbed_s": tb, "testbed_min_s": tb_min, "testbed_call_overhead_s": t0,
        "fmpy_loop_s": jl, "fmpy_loop_min_s": jl_min,
        "testbed_rms_m": res["rms_error"], "fmpy_loop_rms_m": e_rms,
        "ratio": jl / tb,
        "steps": int(round(stop / step)),
        "label": label,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fmus", default=os.environ.get("WAFER_FMU_DIST", str(REPO / "target" / "bench-fmus")))
    ap.add_argument("--spec", default=str(REPO / "python" / "specs" / "default.toml"))
    ap.add_argument("--subset", type=int, help="only the first N runs of the study")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=5, help="timed repetitions of the per-run comparison")
    ap.add_argument("--json", help="write the figures to this file")
    a = ap.parse_args()

    d = Path(a.fmus)
    fmus = {m: d / f"{m}.fmu" for m in MODELS}
    testbed = d / "WaferStageTestbed.fmu"
    missing = [str(p) for p in [*fmus.values(), testbed] if not p.is_file()]
    if missing:
        raise SystemExit(f"missing archives {missing}: run `wafer-fmu export --out {d}`")
    study = load_spec(a.spec, fmu=testbed)
    runs = study.runs()[: a.subset] if a.subset else study.runs()
    print(f"CPU: {cpu()} ({os.cpu_count()} cores); load average {os.getloadavg()[0]:.2f}; study {a.spec}: {len(runs)} runs", flush=True)

    tp = throughput(study, runs, a.workers)
    pr = per_run(fmus, testbed, a.repeat, label="ANN_FSA, full plant (defaults)")
    # The same loop with the cheapest model: PID and one RK4 substep per 1 ms step; the
    # testbed's own computing time shrinks, fmpy's per-call cost does not.
    cheap = per_run(fmus, testbed, a.repeat, controller={"algorithm": "PID"}, plant={"integrator_step": 1e-3},
                    label="PID, 1 RK4 substep")
    print()
    print("| measurement | figure | target | met |")
    print("| --- | --- | --- | --- |")
    print(f"| sweep, {len(runs)} runs: serial, 1 process | {tp['serial_runs_per_s']:.1f} runs/s | | |")
    print(f"| sweep: LocalCluster, {a.workers} workers (warm) | {tp['dask_runs_per_s']:.1f} runs/s = "
          f"{tp['speedup']:.2f}x serial | | |")
    print(f"| sweep: LocalCluster incl. start-up {tp['dask_startup_s']:.1f} s + warm-up {tp['dask_warmup_s']:.1f} s | "
          f"{tp['dask_cold_runs_per_s']:.1f} runs/s = {tp['speedup_cold']:.2f}x serial | | |")
    met = pr["ratio"] >= 100
    print(f"| per run: fmpy 3-FMU loop / testbed FMU | {pr['fmpy_loop_s'] * 1e3:.1f} ms / {pr['testbed_s'] * 1e3:.1f} ms = "
          f"{pr['ratio']:.1f}x | >= 100x | {'yes' if met else '**no**'} |")
    print(f"| per run, cheapest model (PID, plant.integrator_step = 1 ms): fmpy 3-FMU loop / testbed FMU | "
          f"{cheap['fmpy_loop_s'] * 1e3:.1f} ms / {cheap['testbed_s'] * 1e3:.1f} ms = {cheap['ratio']:.1f}x | | |")
    print(f"| testbed: fixed cost of one simulate_fmu call | {pr['testbed_call_overhead_s'] * 1e3:.2f} ms "
          f"({pr['testbed_call_overhead_s'] / pr['testbed_s'] * 100:.0f} % of a run) | | |")
    print(f"| testbed: per internal step (1 ms) | {(pr['testbed_s'] - pr['testbed_call_overhead_s']) / pr['steps'] * 1e6:.2f} us | | |")
    if a.json:
        Path(a.json).write_text(json.dumps({"throughput": tp, "per_run": pr, "per_run_cheap": cheap, "cpu": cpu()}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
