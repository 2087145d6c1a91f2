"""The sweep's task: a batch of closed-loop scans of the testbed FMU.

Runs in the Dask workers (and in the sweep's own process for ``--serial``). The archive is
given as a path (serial) or installed on every worker by the
:class:`wafer_sweep.install.InstallFMU` worker plugin, which carries its bytes (so workers
on other machines need no shared file system, and a worker that restarts after a crash gets
it again); each process extracts it once, keyed by its SHA-256
(:func:`wafer_sweep.testbed.prepare`), and keeps the extraction for later sweeps of the
same archive. A different archive (another SHA-256, whatever its file name) is extracted
apart.

Each process keeps one FMU child process per thread (:class:`wafer_sweep.runner.Runner`),
started by its first batch and reused by every later one, also by later sweeps of the same
archive: the FMU is instantiated once per child and reset between runs; a child that died
(killed, or crashed in the FMU) is started again by the next run, and a run that exceeds
the time limit only costs a restart of the child. See :mod:`wafer_sweep.testbed` for the
statuses of a run.
"""

from __future__ import annotations

import atexit
import threading
import time

from .testbed import METRICS, OUTPUTS, Testbed, empty_result, prepare  # noqa: F401 - re-exported

# digest -> idle runners of this process; a batch takes one and gives it back. They outlive
# the sweep that started them: the next sweep of the same archive (the same SHA-256) on
# this worker gets them running, with their instance; another archive's are closed.
_IDLE: dict[str, list] = {}
_ALL: list = []
_LOCK = threading.Lock()


def _key(digest: str, bed: dict | None) -> str:
    """What a runner runs: the archive's digest, and for a loop study its mapping and options."""
    return digest if bed is None else digest + repr(sorted(bed.items()))


def _take(digest: str, limit: float | None, bed: dict | None = None):
    from .runner import Runner

    key = _key(digest, bed)
    stale = []
    with _LOCK:
        for other in [d for d in _IDLE if d != key]:
            stale += _IDLE.pop(other)
        idle = _IDLE.setdefault(key, [])
        runner = idle.pop() if idle else None
        for r in stale:
            _ALL.remove(r)
    for r in stale:
        r.close()
    if runner is None:
        if bed is None:
            folder, _, _ = prepare(None, digest)
        else:
            from .loop_study import prepare as prepare_loop

            folder = prepare_loop(None, digest)
        runner = Runner(folder, digest, limit, bed)
        with _LOCK:
            _ALL.append(runner)
    runner.limit = limit
    return runner


def _give_back(runner) -> None:
    with _LOCK:
        _IDLE.setdefault(runner.key, []).append(runner)


def installed(digest: str) -> dict:
    """What this process holds of the archive `digest`: {"archive": extracted, "children":
    the process ids of the FMU children running it}. Run on the workers (``Client.run``)
    before a sweep."""
    from . import loop_study
    from .testbed import is_prepared

    with _LOCK:
        children = [r.proc.pid for r in _ALL if r.digest == digest and r.alive]
    return {"archive": is_prepared(digest) or loop_study.is_prepared(digest), "children": children}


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


def run_batch(digest: str, runs, limit: float | None = None, fmu=None, bed: dict | None = None) -> dict:
    """The Dask task: runs in order on this process's FMU child. `fmu` (a path) is needed
    only where the InstallFMU plugin has not prepared the archive (serial use). `bed`: a
    loop study's (LoopStudy.bed), whose archives loop_study.prepare installed.

    Returns {"results": [one per run], "fmu_s": seconds in the FMU's doStep, "fmu_cpu_s":
    CPU seconds in it, "wall_s": seconds of this task, "start_s": seconds spent starting FMU
    children, "starts": how many were started}."""
    t0 = time.perf_counter()
    if fmu is not None:
        if bed is None:
            prepare(fmu, digest)
        else:
            from .loop_study import prepare as prepare_loop

            prepare_loop(fmu, digest)
    runner = _take(digest, limit, bed)
    start_before, starts_before = runner.start_s, runner.starts
    results, fmu_s, cpu_s = [], 0.0, 0.0
    try:
        for res, dt, dc in runner.run_many(runs):
            results.append(res)
            fmu_s += dt
            cpu_s += dc
    finally:
        _give_back(runner)
    return {"results": results, "fmu_s": fmu_s, "fmu_cpu_s": cpu_s, "wall_s": time.perf_counter() - t0,
            "start_s": runner.start_s - start_before, "starts": runner.starts - starts_before}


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
