"""What the sweep tests share: the package on the path, the 16-run study, a spec from its
text, the command line, the testbed archive under test, and a real cluster (a ``dask
scheduler`` and two ``dask worker`` processes on loopback, torn down after the module)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from conftest import REPO, dist_dir, tool

PYTHON_DIR = REPO / "python"
if str(PYTHON_DIR) not in sys.path:
    sys.path.insert(0, str(PYTHON_DIR))

from wafer_sweep.spec import parse_spec  # noqa: E402

# 4 controllers x 2 grid values x 2 Monte-Carlo samples = 16 runs.
SPEC16 = """
controllers = ["PID", "SMC", "FOSTA", "ANN-FSA"]
samples = 2
seed = 7

[parameters]
delta_A = { values = [-0.5, 0.5] }
delta_B = { uniform = [-0.5, 0.5] }

[fixed]
plant.disturbance_amplitude = 0.03
"""


@pytest.fixture(scope="module")
def testbed():
    path = dist_dir() / "WaferStageTestbed.fmu"
    assert path.is_file(), f"missing {path} (set WAFER_FMU_DIST or run the export)"
    return path


def spec_of(text: str, testbed):
    import tomllib

    return parse_spec(tomllib.loads(text), fmu=testbed)


def cli(args, cwd, timeout=120):
    env = dict(os.environ, PYTHONPATH=str(PYTHON_DIR))
    return subprocess.run([sys.executable, "-m", "wafer_sweep.sweep", *map(str, args)], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=timeout)


def sweep_cmd(args):
    return [sys.executable, "-m", "wafer_sweep.sweep", *map(str, args)]


def sweep_env():
    return dict(os.environ, PYTHONPATH=str(PYTHON_DIR))


def data_rows(path) -> int:
    try:
        return max(0, path.read_bytes().count(b"\n") - 1)
    except FileNotFoundError:
        return 0


def wait_for(cond, timeout: float, what: str, proc=None):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return
        if proc is not None and proc.poll() is not None:
            out, err = proc.communicate()
            raise AssertionError(f"{what}: the process ended first ({proc.returncode}):\n{out}\n{err}")
        time.sleep(0.02)
    raise AssertionError(f"timed out waiting for {what}")


def sweep_killing_a_worker(args, cwd, csv_path, cluster, timeout: float = 300) -> tuple[subprocess.CompletedProcess, int]:
    """Runs the sweep command ``args`` on the cluster and kills its second worker (SIGKILL to
    its process group) once sweep.csv holds 4 rows: the finished command and the rows there
    were at the kill."""
    p = subprocess.Popen(sweep_cmd(args), env=sweep_env(), cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True)
    try:
        wait_for(lambda: data_rows(csv_path) >= 4, 90, "the first rows of sweep.csv", p)
        victim = cluster["procs"]["worker2"]
        os.killpg(victim.pid, signal.SIGKILL)
        victim.wait(timeout=10)
        at_kill = data_rows(csv_path)
        stdout, stderr = p.communicate(timeout=timeout)
    finally:
        if p.poll() is None:
            p.kill()
            p.communicate()
    return subprocess.CompletedProcess(p.args, p.returncode, stdout, stderr), at_kill


def stop_group(p: subprocess.Popen) -> None:
    """Kills a process started with start_new_session=True and everything it started."""
    if p.poll() is None:
        try:
            os.killpg(p.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    try:
        p.wait(timeout=10)
    except subprocess.TimeoutExpired:
        pass


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """A dask scheduler and two single-threaded dask workers (with nannies) on 127.0.0.1."""
    d = tmp_path_factory.mktemp("cluster")
    sched_file = d / "scheduler.json"
    dask = tool("dask")
    procs = {}
    logs = []

    def start(name, args):
        log = open(d / f"{name}.log", "w")
        logs.append(log)
        procs[name] = subprocess.Popen([dask, *args], cwd=d, stdout=log, stderr=subprocess.STDOUT,
                                       start_new_session=True, env=sweep_env())

    try:
        start("scheduler", ["scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                            "--scheduler-file", str(sched_file)])
        wait_for(lambda: sched_file.is_file() and sched_file.stat().st_size > 0, 60, "the scheduler", procs["scheduler"])
        address = json.loads(sched_file.read_text())["address"]
        for i in (1, 2):
            start(f"worker{i}", ["worker", address, "--nthreads", "1", "--nworkers", "1", "--host", "127.0.0.1",
                                 "--no-dashboard", "--name", f"w{i}", "--local-directory", str(d / f"w{i}")])
        from dask.distributed import Client

        with Client(address, timeout=30) as c:
            c.wait_for_workers(2, timeout=60)
        yield {"address": address, "procs": procs, "dir": d}
    finally:
        for name in [n for n in procs if n != "scheduler"] + ["scheduler"]:
            if name in procs:
                stop_group(procs[name])
        for log in logs:
            log.close()
