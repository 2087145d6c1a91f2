"""The sweep's task: a batch of closed-loop scans of the testbed FMU.

Runs in the Dask workers (and in the sweep's own process for ``--serial``). The archive is
given as a path (serial) or installed on every worker by the :class:`InstallFMU` worker
plugin, which carries its bytes (so workers on other machines need no shared file system,
and a worker that restarts after a crash gets it again); each process extracts it once,
keyed by its SHA-256 (:func:`wafer_sweep.testbed.prepare`).

Each process keeps one FMU child process per thread (:class:`wafer_sweep.runner.Runner`),
started by its first batch and reused by every later one: the FMU is instantiated once per
child and reset between runs, and a run that exceeds the time limit only costs a restart of
the child. See :mod:`wafer_sweep.testbed` for the statuses of a run.
"""

from __future__ import annotations

import atexit
import threading
import time

from .testbed import METRICS, OUTPUTS, Testbed, empty_result, prepare  # noqa: F401 - re-exported

try:
    from distributed.diagnostics.plugin import WorkerPlugin
except ImportError:  # serial use without distributed
    WorkerPlugin = object


class InstallFMU(WorkerPlugin):
    """Extracts the archive on every worker of the cluster, also on workers that join or
    restart later."""

    def __init__(self, data: bytes, digest: str):
        self.data = data
        self.digest = digest
        self.name = f"wafer-sweep-fmu-{digest[:16]}"

    def setup(self, worker=None):
        prepare(self.data, self.digest)


# (digest, limit) -> idle runners of this process; a batch takes one and gives it back.
_IDLE: dict[tuple, list] = {}
_ALL: list = []
_LOCK = threading.Lock()


def _take(digest: str, limit: float | None):
    from .runner import Runner

    with _LOCK:
        idle = _IDLE.setdefault((digest, limit), [])
        if idle:
            return idle.pop()
    unzipdir, _, _ = prepare(None, digest)
    r = Runner(unzipdir, digest, limit)
    with _LOCK:
        _ALL.append(r)
    return r


def _give_back(runner) -> None:
    with _LOCK:
        _IDLE.setdefault((runner.digest, runner.limit), []).append(runner)


@atexit.register
def close_runners() -> None:
    """Ends this process's FMU children (they also exit by themselves when it dies)."""
    with _LOCK:
        runners = list(_ALL)
        _ALL.clear()
        _IDLE.clear()
    for r in runners:
        try:
            r.close()
        except Exception:  # noqa: BLE001
            pass


def run_batch(digest: str, runs, limit: float | None = None, fmu=None) -> dict:
    """The Dask task: runs in order on this process's FMU child. `fmu` (a path) is needed
    only where the InstallFMU plugin has not prepared the archive (serial use).

    Returns {"results": [one per run], "fmu_s": seconds in the FMU's doStep, "fmu_cpu_s":
    CPU seconds in it, "wall_s": seconds of this task, "start_s": seconds spent starting FMU
    children}."""
    t0 = time.perf_counter()
    if fmu is not None:
        prepare(fmu, digest)
    runner = _take(digest, limit)
    start_before = runner.start_s
    results, fmu_s, cpu_s = [], 0.0, 0.0
    try:
        for r in runs:
            res, dt, dc = runner.run(r)
            results.append(res)
            fmu_s += dt
            cpu_s += dc
    finally:
        _give_back(runner)
    return {"results": results, "fmu_s": fmu_s, "fmu_cpu_s": cpu_s, "wall_s": time.perf_counter() - t0,
            "start_s": runner.start_s - start_before}


# -- in-process use (no time limit) ------------------------------------------------------

_BEDS: dict[str, Testbed] = {}


def run_one(run, unzipdir, md, default_step) -> dict:
    """One scan in this process, on an instance kept for the archive at `unzipdir`."""
    bed = _BEDS.get(unzipdir)
    if bed is None:
        bed = _BEDS[unzipdir] = Testbed(unzipdir, md, default_step)
    return bed.run(run.index, run.start_values, run.stop_time)


def failed(run, message: str) -> dict:
    """The record of a run whose task itself was lost (e.g. every worker that ran it died)."""
    out = empty_result(run.index)
    out["message"] = message
    return out
