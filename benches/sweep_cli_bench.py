"""Throughput of the sweep as the command line runs it: whole invocations on a running
cluster against whole serial invocations, and where their fixed costs go.

1. A cluster is started once: a ``dask scheduler`` and ``--workers`` (2) ``dask worker``
   processes (one thread each) on loopback, as README tells users to run one.
2. The study (default: ``python/specs/default.toml`` with ``--noise-seeds 5`` noise seeds,
   11 x 11 x 4 x 5 = 2,420 full scans) is run by whole invocations, each a new process:
   ``python -m wafer_sweep.sweep --spec ... --scheduler ADDRESS`` and
   ``python -m wafer_sweep.sweep --spec ... --serial`` (imports, client connection, package
   upload, FMU install, the FMU children, the runs, CSV, figures and summary; the wall time
   from the start of the process to its end). The first cluster invocation meets cold
   workers (nothing installed, no FMU child); then ``--pairs`` (3) pairs alternate S C C S
   S C, so that other load falls on both sides alike; warm cluster invocations find the
   package, the archive and the FMU children on the workers. Every sweep.csv must equal the
   first serial one, byte for byte.
3. The in-process figure (``benches/sweep_bench.py``'s blocks: both sides inside this one
   process, on the same cluster) and the two-core ceiling: two serial invocations at once,
   each its own FMU child on its own core, against one alone; 2 x alone / together is the
   most any 2-worker sweep can gain on this machine (two busy cores share caches and memory).

Run from the repository root with the project's virtualenv::

    .venv/bin/python benches/sweep_cli_bench.py [--fmus DIR] [--spec FILE] [--noise-seeds N]
                                                [--workers N] [--pairs N] [--json FILE]

DIR holds WaferStageTestbed.fmu and defaults to ``$WAFER_FMU_DIST`` or ``dist``. Never
asserts a timing; the load average is printed with each invocation.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benches"))
sys.path.insert(0, str(REPO / "python"))

EXECUTED = re.compile(r"(\d+) runs executed in ([0-9.]+) s")
FIXED = re.compile(r"^fixed costs: (.*)$", re.M)
STARTED = re.compile(r"starting (\d+) FMU children ([0-9.]+) s")


def sweep_env() -> dict:
    return dict(os.environ, PYTHONPATH=str(REPO / "python"))


class Cluster:
    """A dask scheduler and `workers` single-threaded dask workers on 127.0.0.1."""

    def __init__(self, workers: int, root: Path):
        dask = str(Path(sys.executable).parent / "dask")
        self.procs = []
        sched = root / "scheduler.json"
        self._start([dask, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard", "--scheduler-file",
                     str(sched)], root / "scheduler.log")
        deadline = time.monotonic() + 60
        while not (sched.is_file() and sched.stat().st_size > 0):
            if time.monotonic() > deadline:
                raise SystemExit("the dask scheduler did not start")
            time.sleep(0.05)
        self.address = json.loads(sched.read_text())["address"]
        for i in range(workers):
            self._start([dask, "worker", self.address, "--nthreads", "1", "--nworkers", "1", "--host", "127.0.0.1",
                         "--no-dashboard", "--name", f"w{i}", "--local-directory", str(root / f"w{i}")],
                        root / f"worker{i}.log")
        from dask.distributed import Client

        with Client(self.address, timeout=30) as c:
            c.wait_for_workers(workers, timeout=60)

    def _start(self, cmd, log: Path):
        with open(log, "w") as f:
            self.procs.append(subprocess.Popen(cmd, stdout=f, stderr=subprocess.STDOUT, start_new_session=True,
                                               env=sweep_env()))

    def close(self):
        for p in reversed(self.procs):
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        for p in reversed(self.procs):
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()


def parse(stdout: str) -> dict:
    """The figures one invocation prints: runs, execution time, fixed costs by name."""
    runs, executed = EXECUTED.search(stdout).groups()
    phases = {}
    hit = FIXED.search(stdout)
    if hit is None:  # a version of the tool that does not time its fixed costs
        return {"runs": int(runs), "executed_s": float(executed), "phases": phases}
    fixed = hit.group(1)
    hit = STARTED.search(fixed)
    phases["FMU children"] = float(hit.group(2)) if hit else 0.0  # within the execution
    for part in STARTED.sub("", fixed).split(", "):
        if part.strip():
            name, value = part.rsplit(" ", 2)[0], part.rsplit(" ", 2)[1]
            phases[name] = float(value)
    return {"runs": int(runs), "executed_s": float(executed), "phases": phases}


def invoke(spec: Path, fmu: Path, out: Path, mode: list[str]) -> dict:
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "wafer_sweep.sweep", "--spec", str(spec), "--fmu", str(fmu), *mode,
                        "--out", str(out), "--quiet"], capture_output=True, text=True, env=sweep_env(), cwd=REPO)
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        raise SystemExit(f"{' '.join(mode)} failed ({p.returncode}):\n{p.stdout}\n{p.stderr}")
    fig = parse(p.stdout)
    fig["wall_s"] = wall
    # Interpreter exit and what no phase covers (the FMU children start inside the execution).
    fig["rest_s"] = wall - fig["executed_s"] - sum(v for k, v in fig["phases"].items() if k != "FMU children")
    fig["load"] = os.getloadavg()[0]
    fig["csv"] = (out / "sweep.csv").read_bytes()
    return fig


def together(spec: Path, fmu: Path, tmp: Path) -> list[float]:
    """Two serial invocations started at once: their execution times."""
    procs = [subprocess.Popen([sys.executable, "-m", "wafer_sweep.sweep", "--spec", str(spec), "--fmu", str(fmu),
                               "--serial", "--out", str(tmp / f"both{i}"), "--quiet"], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True, env=sweep_env(), cwd=REPO) for i in (0, 1)]
    outs = [p.communicate()[0] for p in procs]
    return [parse(o)["executed_s"] for o in outs]


def write_spec(spec: Path, noise_seeds: int, path: Path) -> None:
    text = spec.read_text()
    if noise_seeds:
        text = re.sub(r"^(seed = .*)$", rf"\1\nnoise_seeds = {list(range(1, noise_seeds + 1))}", text, count=1,
                      flags=re.M)
    path.write_text(text)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fmus", default=os.environ.get("WAFER_FMU_DIST", str(REPO / "dist")))
    ap.add_argument("--spec", default=str(REPO / "python" / "specs" / "default.toml"))
    ap.add_argument("--noise-seeds", type=int, default=5, help="noise seeds 1..N as one more grid dimension (0: the spec's)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--pairs", type=int, default=3, help="warm serial / cluster pairs (S C C S ...)")
    ap.add_argument("--blocks", type=int, default=4, help="blocks of the in-process figure (0: not measured)")
    ap.add_argument("--json", help="write the figures to this file")
    a = ap.parse_args()
    for name, value, low in (("--workers", a.workers, 1), ("--pairs", a.pairs, 1), ("--blocks", a.blocks, 0),
                             ("--noise-seeds", a.noise_seeds, 0)):
        if value < low:
            print(f"error: {name} {value}: expected an integer >= {low}", file=sys.stderr)
            return 2
    fmu = Path(a.fmus) / "WaferStageTestbed.fmu"
    if not fmu.is_file():
        print(f"error: missing {fmu}: run `wafer-fmu export --out {a.fmus}`", file=sys.stderr)
        return 2

    from sweep_bench import cpu, load_study, throughput

    tmp = Path(tempfile.mkdtemp(prefix="sweep-cli-bench-"))
    spec = tmp / "study.toml"
    write_spec(Path(a.spec), a.noise_seeds, spec)
    cluster = None
    try:
        t0 = time.perf_counter()
        cluster = Cluster(a.workers, tmp)
        t_cluster = time.perf_counter() - t0
        print(f"CPU: {cpu()} ({os.cpu_count()} cores); load average {os.getloadavg()[0]:.2f}; cluster of "
              f"{a.workers} workers at {cluster.address} started in {t_cluster:.2f} s", flush=True)
        scheduler = ["--scheduler", cluster.address]
        inv = {"serial": [], "cold": [], "warm": []}

        def run(kind, k):
            fig = invoke(spec, fmu, tmp / f"{kind}{k}", ["--serial"] if kind == "serial" else scheduler)
            inv[kind].append(fig)
            print(f"  {kind:>6} {k + 1}: {fig['runs']} runs, {fig['wall_s']:6.2f} s (execution {fig['executed_s']:.2f} s; "
                  f"load {fig['load']:.2f})", flush=True)

        run("cold", 0)
        for k in range(a.pairs):
            for kind in (("serial", "warm") if k % 2 == 0 else ("warm", "serial")):
                run(kind, k)
        reference = inv["serial"][0]["csv"]
        identical = all(f["csv"] == reference for fs in inv.values() for f in fs)

        alone = statistics.median(f["executed_s"] for f in inv["serial"])
        both = together(spec, fmu, tmp)
        ceiling = 2 * alone / max(both)
        print(f"  two serial invocations at once: execution {both[0]:.2f} s and {both[1]:.2f} s, one alone "
              f"{alone:.2f} s", flush=True)

        in_process = None
        if a.blocks:
            study = load_study(Path(a.spec), fmu, a.noise_seeds)
            runs = study.runs()
            (tmp / "blocks").mkdir()
            tp = throughput(study, runs, cluster.address, a.blocks, tmp / "blocks")
            in_process = {"speedup": tp["serial"].wall_s / tp["cluster"].wall_s, "identical": tp["identical"],
                          "serial_s": tp["serial"].wall_s, "cluster_s": tp["cluster"].wall_s,
                          "overhead": tp["cluster"].overhead, "load_min": tp["load_min"], "load_max": tp["load_max"]}
    finally:
        if cluster is not None:
            cluster.close()
        shutil.rmtree(tmp, ignore_errors=True)

    med = {k: statistics.median(f["wall_s"] for f in v) for k, v in inv.items()}
    pairs = [s["wall_s"] / w["wall_s"] for s, w in zip(inv["serial"], inv["warm"])]
    loads = [f["load"] for fs in inv.values() for f in fs]
    n = inv["serial"][0]["runs"]
    print()
    print("| measurement | figure |")
    print("| --- | --- |")
    print(f"| serial invocation (`--serial`), {n} runs | {med['serial']:.2f} s (median of {len(inv['serial'])}) |")
    print(f"| cluster invocation (`--scheduler`), cold workers | {med['cold']:.2f} s |")
    print(f"| cluster invocation, warm workers | {med['warm']:.2f} s (median of {len(inv['warm'])}) |")
    print(f"| speed-up through the command line, cold | {med['serial'] / med['cold']:.2f}x |")
    print(f"| speed-up through the command line, warm | {med['serial'] / med['warm']:.2f}x (pairs: "
          f"{', '.join(f'{r:.2f}' for r in pairs)}) |")
    if in_process is not None:
        print(f"| speed-up in process (sweep_bench blocks) | {in_process['speedup']:.2f}x ({in_process['serial_s']:.2f} s / "
              f"{in_process['cluster_s']:.2f} s, overhead {in_process['overhead'] * 100:.1f} %) |")
    print(f"| two-core ceiling: 2 x one serial execution / two at once | {ceiling:.2f}x (2 x {alone:.2f} s / "
          f"{max(both):.2f} s) |")
    print(f"| every sweep.csv == the serial one, byte for byte | {identical and (in_process is None or in_process['identical'])} |")
    print(f"| load average during the invocations | {min(loads):.2f}-{max(loads):.2f} |")
    print()
    print("fixed costs per invocation (medians, s):")
    names = list(dict.fromkeys(k for fs in inv.values() for f in fs for k in f["phases"]))
    print("| cost | serial | cluster, cold | cluster, warm |")
    print("| --- | --- | --- | --- |")
    for name in names + ["execution (FMU children included)", "exit and the rest", "whole invocation"]:
        cells = []
        for kind in ("serial", "cold", "warm"):
            key = {"execution (FMU children included)": "executed_s", "exit and the rest": "rest_s", "whole invocation": "wall_s"}.get(name)
            vals = [f[key] if key else f["phases"].get(name) for f in inv[kind]]
            vals = [v for v in vals if v is not None]
            cells.append(f"{statistics.median(vals):.2f}" if vals else "")
        print(f"| {name} | {' | '.join(cells)} |")
    if a.json:
        Path(a.json).write_text(json.dumps({
            "runs": n, "cpu": cpu(), "median_s": med, "pairs": pairs, "ceiling": ceiling, "in_process": in_process,
            "identical": identical, "invocations": {k: [{x: y for x, y in f.items() if x != "csv"} for f in v]
                                                    for k, v in inv.items()},
        }, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
