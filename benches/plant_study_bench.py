"""What a study of a plant of one's own costs (:mod:`wafer_sweep.loop_study`), against the
loop itself and the machine's two-core ceiling, measured in the same run.

1. Per run on a warm worker: a study's runs through its FMU child process (the runner the
   serial sweep and every Dask worker use: a ``wafer_fmu.Loop`` with the archives opened
   once, one request and one result per run over its pipes) against the loop itself in this
   process (``Loop.metrics``: ``master::simulate`` on the loaded archives and the metrics),
   for StickSlipStage of ``tests/plants`` as FMI 3.0 Co-Simulation and FMI 3.0 Model
   Exchange. Blocks alternate loop, worker, worker, loop, ... so that other load falls on
   both alike; the ratio is the median over the blocks.
2. Throughput of a 2-worker study of ``--runs`` (2,000) runs on a running LocalCluster
   (warmed by a first study, as a cluster that has run one before), against the two-core
   ceiling measured in the same run: two serial studies of half the runs each at the same
   time, each in its own process and FMU child (what two cores give two independent
   streams of the same runs), and one serial study alone.
3. The client's memory (tracemalloc peak, the Python heap) for a study of ``--runs`` and of
   ten times as many short runs.

Prints a table. Never asserts a timing. Run from the repository root with the project's
virtualenv (the installed package, ``pip install .``)::

    .venv/bin/python benches/plant_study_bench.py [--fmus DIR] [--runs N] [--blocks N] [--json FILE]

DIR holds ScanTrajectory.fmu and WaferStageController.fmu (default ``$WAFER_FMU_DIST`` or
``target/bench-fmus``).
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
import tomllib
import tracemalloc
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "python"))

import foreign_plants as fp  # noqa: E402
from wafer_sweep.engine import Stats, run_dask, run_serial, serial_runner, local_cluster  # noqa: E402
from wafer_sweep.loop_study import parse_loop_spec  # noqa: E402

STOP = 0.5  # s per run: 0.3 s at standstill, then the scan's first acceleration


def spec_text(plant: Path, fmus: Path, samples: int, stop: float = STOP) -> str:
    maps = ", ".join(f'"{m}"' for m in fp.map_args("StickSlipStage")[1::2])
    return (f'plant = "{plant}"\nmap = [{maps}]\nfmus = "{fmus}"\ncontrollers = ["PID", "ANN-FSA"]\n'
            f'stop_time = {stop!r}\nsamples = {samples}\nseed = 1\n[parameters]\n'
            '"plant.m_kg" = { normal = [10.0, 0.5] }\n"plant.F_coulomb_N" = { uniform = [0.5, 1.0] }\n')


def study_of(text: str):
    return parse_loop_spec(tomllib.loads(text))


def per_run(plant: Path, fmus: Path, blocks: int, n: int) -> dict:
    """Median over blocks of (loop alone, warm worker) seconds per run."""
    from wafer_fmu import Loop

    study = study_of(spec_text(plant, fmus, n // 2))
    runs = study.runs()
    loop = Loop(plant=plant, map=dict(m.split("=", 1) for m in study.map), controller=study.controller_fmu,
                trajectory=study.trajectory_fmu, plant_interface=study.interface)
    runner = serial_runner(study, None)
    try:
        list(runner.run_many(runs[:2]))  # the child started and warm
        loop.metrics(runs[0].start_values, stop=STOP)
        alone, worker = [], []
        for b in range(blocks):
            for side in (("loop", "worker") if b % 2 == 0 else ("worker", "loop")):
                t0 = time.perf_counter()
                if side == "loop":
                    for r in runs:
                        loop.metrics(r.start_values, stop=STOP)
                    alone.append((time.perf_counter() - t0) / len(runs))
                else:
                    out = [res for res, _, _ in runner.run_many(runs)]
                    assert all(r["status"] == "ok" for r in out), out[:2]
                    worker.append((time.perf_counter() - t0) / len(runs))
    finally:
        runner.close()
    ratios = [w / a for w, a in zip(worker, alone)]
    return {"loop_s": statistics.median(alone), "worker_s": statistics.median(worker),
            "ratio": statistics.median(ratios), "ratios": ratios, "runs_per_block": len(runs)}


SERIAL_CHILD = """
import sys, time, tomllib
from wafer_sweep.engine import run_serial
from wafer_sweep.loop_study import parse_loop_spec
study = parse_loop_spec(tomllib.loads(open(sys.argv[1]).read()))
runs = study.runs()
run_serial(study, runs[:4], progress=False)   # the child started and warm, as a worker's
print("ready", flush=True)
sys.stdin.readline()
t0 = time.perf_counter()
out = run_serial(study, runs, progress=False)
print(time.perf_counter() - t0, sum(r["status"] == "ok" for r in out), flush=True)
"""


def serial_processes(spec: Path, count: int) -> float:
    """Wall time of `count` serial studies of `spec` started at the same instant, each in its
    own process (after their start-up, to the end of the last one's runs as it timed them)."""
    procs = [subprocess.Popen([sys.executable, "-c", SERIAL_CHILD, str(spec)], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True) for _ in range(count)]
    for p in procs:
        assert p.stdout.readline().strip() == "ready"
    for p in procs:
        p.stdin.write("go\n")
        p.stdin.flush()
    took = []
    for p in procs:
        seconds, ok = p.stdout.readline().split()
        assert int(ok) > 0
        took.append(float(seconds))
        p.wait()
    return max(took)


def throughput(plant: Path, fmus: Path, n: int, tmp: Path) -> dict:
    from dask.distributed import Client

    half = tmp / "half.toml"
    half.write_text(spec_text(plant, fmus, n // 4))  # 2 controllers x n/4 samples = n/2 runs
    whole = study_of(spec_text(plant, fmus, n // 2))
    one = serial_processes(half, 1)
    two = serial_processes(half, 2)
    cluster = local_cluster(2)
    try:
        with Client(cluster) as client:
            client.wait_for_workers(2)
            run_dask(whole, client=client, runs=whole.runs()[:40], progress=False)  # warm workers
            stats = Stats()
            t0 = time.perf_counter()
            res = run_dask(whole, client=client, progress=False, stats=stats)
            dask_s = time.perf_counter() - t0
    finally:
        cluster.close()
    assert all(r["status"] == "ok" for r in res)
    runs = len(res)
    return {"runs": runs, "serial_half_s": one, "two_serial_halves_s": two, "cluster_s": dask_s,
            "ceiling_runs_per_s": runs / two, "one_core_runs_per_s": (runs / 2) / one,
            "cluster_runs_per_s": runs / dask_s, "of_ceiling": two / dask_s, "overhead": stats.overhead}


def client_memory(plant: Path, fmus: Path, n: int) -> dict:
    out = {}
    for runs in (n, 10 * n):
        study = study_of(spec_text(plant, fmus, runs // 2, stop=0.01))
        cluster = local_cluster(2)
        try:
            from dask.distributed import Client

            with Client(cluster) as client:
                client.wait_for_workers(2)
                tracemalloc.start()
                res = run_dask(study, client=client, progress=False)
                _, peak = tracemalloc.get_traced_memory()
                tracemalloc.stop()
        finally:
            cluster.close()
        assert len(res) == runs
        out[runs] = peak
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fmus", type=Path, default=Path(os.environ.get("WAFER_FMU_DIST", "target/bench-fmus")))
    ap.add_argument("--runs", type=int, default=2000)
    ap.add_argument("--blocks", type=int, default=4)
    ap.add_argument("--json", type=Path)
    a = ap.parse_args(argv)
    fmus = a.fmus.resolve()
    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        plants = {k: fp.build("StickSlipStage", k, tmp / "plants") for k in ("cs3", "me3")}
        result = {"load_average_start": load}
        for kind, plant in plants.items():
            result[f"per_run_{kind}"] = per_run(plant, fmus, a.blocks, 200)
        result["throughput"] = throughput(plants["me3"], fmus, a.runs, tmp)
        result["client_memory"] = client_memory(plants["me3"], fmus, a.runs)
    result["load_average_end"] = os.getloadavg()[0]
    rows = [("measurement", "figure", "target", "met")]
    for kind, name in (("cs3", "FMI 3.0 Co-Simulation"), ("me3", "FMI 3.0 Model Exchange")):
        r = result[f"per_run_{kind}"]
        rows.append((f"per run, StickSlipStage {name}: warm worker / the loop itself",
                     f"{r['worker_s'] * 1e3:.2f} ms / {r['loop_s'] * 1e3:.2f} ms = {r['ratio']:.3f}x "
                     f"(blocks {', '.join(f'{x:.3f}' for x in r['ratios'])})", "<= 1.1x",
                     "yes" if r["ratio"] <= 1.1 else "**no**"))
    t = result["throughput"]
    rows.append((f"{t['runs']} runs: one serial study of half alone / two at once",
                 f"{t['serial_half_s']:.2f} s / {t['two_serial_halves_s']:.2f} s "
                 f"(two-core ceiling {t['ceiling_runs_per_s']:.1f} runs/s)", "", ""))
    rows.append((f"{t['runs']} runs on a warm 2-worker LocalCluster", f"{t['cluster_s']:.2f} s = "
                 f"{t['cluster_runs_per_s']:.1f} runs/s, {t['of_ceiling'] * 100:.1f} % of the ceiling "
                 f"(overhead {t['overhead'] * 100:.1f} %)", ">= 95 %", "yes" if t["of_ceiling"] >= 0.95 else "**no**"))
    m = result["client_memory"]
    small, large = sorted(m)
    rows.append((f"client memory (Python heap peak), {small} / {large} runs",
                 f"{m[small] / 2**20:.1f} MiB / {m[large] / 2**20:.1f} MiB "
                 f"({(m[large] - m[small]) / (large - small) / 1024:.2f} KiB per run more)", "flat",
                 "yes" if m[large] < 2 * m[small] else "**no**"))
    for r in rows:
        print("| " + " | ".join(r) + " |")
        if r[0] == "measurement":
            print("| --- | --- | --- | --- |")
    print(f"load average {load:.2f} at the start, {result['load_average_end']:.2f} at the end")
    if a.json:
        a.json.write_text(json.dumps(result, indent=1, default=str) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
