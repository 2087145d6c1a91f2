"""The sweep's task: closed-loop scans of the testbed FMU through ``fmpy.simulate_fmu``.

Runs in the Dask workers (and in-process for ``--serial``). The archive is given as a path
(serial) or installed on every worker by the :class:`InstallFMU` worker plugin, which
carries its bytes (so workers on other machines need no shared file system, and a worker
that restarts after a crash gets it again); each process extracts it once, keyed by its
SHA-256, and keeps the unzip directory and the model description for every later task.

Status of a run: ``ok``; ``diverged`` (the FMU's Boolean ``diverged``: |tracking error|
exceeded ``divergence_limit``, the loop stopped, the metrics are those up to that point);
``failed`` (fmpy or the FMU raised, e.g. a parameter outside its range, or a metric is not
finite). The FMU's warning and error log messages are kept as the run's message.
"""

from __future__ import annotations

import atexit
import math
import os
import re
import shutil
import tempfile
from pathlib import Path

OUTPUTS = ("rms_error", "peak_error", "current_rms", "diverged")
METRICS = ("rms_error", "peak_error", "current_rms")
_DIVERGED_AT = re.compile(r"diverged at t = ([-+0-9.eE]+)")

# sha256 -> (unzip directory, model description, default step)
_CACHE: dict[str, tuple[str, object, float]] = {}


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


def prepare(fmu, digest: str):
    """(unzip directory, model description, default internal step) of the archive, extracted
    once per process. `fmu` is a path, the archive's bytes, or None (already installed)."""
    hit = _CACHE.get(digest)
    if hit is not None:
        return hit
    if fmu is None:
        raise RuntimeError(f"the testbed archive {digest[:16]} is not installed in this process (InstallFMU plugin missing)")
    from fmpy import extract, read_model_description

    root = tempfile.mkdtemp(prefix=f"wafer-sweep-{os.getpid()}-")
    atexit.register(shutil.rmtree, root, ignore_errors=True)
    if isinstance(fmu, (bytes, bytearray, memoryview)):
        archive = Path(root) / "testbed.fmu"
        archive.write_bytes(bytes(fmu))
    else:
        archive = Path(fmu)
    unzipdir = extract(str(archive), unzipdir=str(Path(root) / "unzipped"))
    md = read_model_description(str(archive))
    step = next((float(v.start) for v in md.modelVariables if v.name == "step"), 1e-3)
    _CACHE[digest] = (unzipdir, md, step)
    return _CACHE[digest]


def _simulate(unzipdir, md, start_values, stop, outputs, logger):
    from fmpy import simulate_fmu

    return simulate_fmu(
        unzipdir,
        model_description=md,
        validate=False,
        start_values=dict(start_values),
        stop_time=stop,
        output_interval=stop,
        output=list(outputs),
        debug_logging=True,  # the FMU logs only enabled categories; we keep warnings and errors
        logger=logger,
    )


def run_one(run, unzipdir, md, default_step) -> dict:
    """Runs one scan; never raises: a problem becomes status "failed" with its message."""
    messages: list[str] = []

    def logger(_env, _instance, status, _category, message):
        if status >= 1:  # fmi2Warning and worse
            text = message.decode("utf-8", "replace") if isinstance(message, bytes) else str(message)
            messages.append(text)

    out = {"index": run.index, "status": "failed", "message": "", "diverged_at": None, "stop_time": None}
    out.update({m: None for m in METRICS})
    try:
        step = float(run.start_values.get("step", default_step))
        stop = run.stop_time
        if stop == "duration":
            res = _simulate(unzipdir, md, run.start_values, step, ["trajectory.duration"], logger)
            stop = float(res["trajectory.duration"][-1])
            messages.clear()
        n = max(1, round(float(stop) / step))
        stop = n * step  # a whole number of internal steps, as the native master does
        out["stop_time"] = stop
        res = _simulate(unzipdir, md, run.start_values, stop, OUTPUTS, logger)
        last = res[-1]
        for m in METRICS:
            out[m] = float(last[m])
        if bool(last["diverged"]):
            out["status"] = "diverged"
            for msg in messages:
                hit = _DIVERGED_AT.search(msg)
                if hit:
                    out["diverged_at"] = float(hit.group(1))
                    break
        elif not all(math.isfinite(out[m]) for m in METRICS):
            out["status"] = "failed"
            messages.append("a metric is not finite")
        else:
            out["status"] = "ok"
    except Exception as e:  # noqa: BLE001 - the run is recorded, not lost
        out["status"] = "failed"
        messages.append(f"{type(e).__name__}: {e}")
    out["message"] = " | ".join(dict.fromkeys(messages))  # de-duplicated, in order
    return out


def run_chunk(fmu, digest: str, runs) -> list[dict]:
    """The Dask task: a few runs (a chunk keeps the scheduler overhead small). `fmu` is None
    on a cluster (the InstallFMU plugin has extracted it)."""
    unzipdir, md, step = prepare(fmu, digest)
    return [run_one(r, unzipdir, md, step) for r in runs]


def failed(run, message: str) -> dict:
    """The record of a run whose task itself was lost (a crashed worker)."""
    out = {"index": run.index, "status": "failed", "message": message, "diverged_at": None, "stop_time": None}
    out.update({m: None for m in METRICS})
    return out
