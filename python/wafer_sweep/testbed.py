"""One reusable instance of the testbed FMU: the scans of a process, one after the other.

The archive is extracted once per process (:func:`prepare`); :class:`Testbed` instantiates
it once with ``fmpy.fmi2.FMU2Slave`` and runs every scan on that instance, with ``fmi2Reset``
in between (the FMU's reset leaves an instance that works like a new one). A run makes
exactly the FMI calls that one ``fmpy.simulate_fmu(..., output_interval=stop)`` call makes
(setupExperiment with the stop time, the start values in modelDescription order,
enter/exitInitializationMode, one doStep over the whole scan, the outputs, terminate), so
the metrics, statuses and messages are those of ``simulate_fmu``, byte for byte; it saves
the per-run loading of the shared library, the instantiation and fmpy's recorder.

A run whose FMI calls raised leaves its instance behind (as ``simulate_fmu`` does); the next
run starts on a new instance.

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
import time
from pathlib import Path

OUTPUTS = ("rms_error", "peak_error", "current_rms", "diverged")
METRICS = ("rms_error", "peak_error", "current_rms")
_DIVERGED_AT = re.compile(r"diverged at t = ([-+0-9.eE]+)")

# sha256 -> (unzip directory, model description, default step)
_CACHE: dict[str, tuple[str, object, float]] = {}


def is_prepared(digest: str) -> bool:
    """Whether this process has extracted the archive with this SHA-256."""
    return digest in _CACHE


def prepare(fmu, digest: str):
    """(unzip directory, model description, default internal step) of the archive, extracted
    once per process. `fmu` is a path, the archive's bytes, an unzip directory, or None
    (already prepared in this process)."""
    hit = _CACHE.get(digest)
    if hit is not None:
        return hit
    if fmu is None:
        raise RuntimeError(f"the testbed archive {digest[:16]} is not installed in this process (the InstallFMU worker plugin is missing)")
    from fmpy import extract, read_model_description

    if not isinstance(fmu, (bytes, bytearray, memoryview)) and Path(fmu).is_dir():
        unzipdir = str(fmu)
        md = read_model_description(str(Path(unzipdir) / "modelDescription.xml"))
    else:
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


# fmpy formats an FMU's variadic log call in a native proxy that forwards to one Python
# logger per process (the last one registered). So the instances of this module register
# one logger that is never freed, and it hands the messages of the running scan to _SINK
# (messages outside a scan, also of other FMUs: warnings and errors to fmpy's printer).
_SINK: list = [None]
_LOGGER = None


def _log(env, instance, status, category, message):
    sink = _SINK[0]
    if sink is None:  # outside a scan (e.g. fmi2FreeInstance): warnings and errors printed
        if status >= 1:
            from fmpy.fmi1 import printLogMessage

            printLogMessage(env, instance, status, category, message)
        return
    if status >= 1:  # fmi2Warning and worse
        sink.append(message.decode("utf-8", "replace") if isinstance(message, bytes) else str(message))


def _callbacks():
    """A new fmi2CallbackFunctions (one per instance, as fmpy makes them) with the logger;
    makes it the proxy's logger again (another fmpy instantiation in this process, e.g. a
    simulate_fmu call, replaces it with its own, which dies with that call)."""
    global _LOGGER
    from ctypes import byref

    from fmpy import calloc, free
    from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                           fmi2CallbackLoggerTYPE)
    from fmpy.logging import addLoggerProxy

    if _LOGGER is None:
        _LOGGER = (fmi2CallbackLoggerTYPE(_log), fmi2CallbackAllocateMemoryTYPE(calloc), fmi2CallbackFreeMemoryTYPE(free))
    cb = fmi2CallbackFunctions()
    cb.logger, cb.allocateMemory, cb.freeMemory = _LOGGER
    addLoggerProxy(byref(cb))
    return cb


def empty_result(index: int) -> dict:
    out = {"index": index, "status": "failed", "message": "", "diverged_at": None, "stop_time": None}
    out.update({m: None for m in METRICS})
    return out


class Testbed:
    """The scans of one process on one FMU instance (reset between runs)."""

    def __init__(self, unzipdir: str, md, default_step: float):
        self.unzipdir, self.md, self.default_step = unzipdir, md, default_step
        self.vars = {v.name: v for v in md.modelVariables}
        self.real_out = [self.vars[n].valueReference for n in METRICS]
        self.bool_out = [self.vars["diverged"].valueReference]
        self.duration_vr = [self.vars["trajectory.duration"].valueReference]
        self.messages: list[str] = []
        self.fmu = None
        self.used = False  # the instance has run since it was instantiated or reset
        self.fmu_s = 0.0  # time spent in the FMU's doStep, summed over the runs
        self.fmu_cpu_s = 0.0  # the CPU time of this process in those doSteps

    # -- the instance ----------------------------------------------------------------------

    def _ready(self):
        """An instance in the instantiated state: new, or reset after a run."""
        if self.fmu is not None and self.used:
            try:
                self.fmu.reset()
            except Exception:  # noqa: BLE001 - a new instance instead
                self.fmu = None
                self.messages.clear()
        if self.fmu is None:
            from fmpy.fmi2 import FMU2Slave

            # As simulate_fmu(debug_logging=True, logger=..., validate=False) instantiates it
            # (the FMU logs only enabled categories; we keep warnings and errors), but with
            # this module's logger, which lives as long as the process (see _callbacks).
            fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzipdir,
                            modelIdentifier=self.md.coSimulation.modelIdentifier, requireFunctions=False)
            fmu.instantiate(visible=False, callbacks=_callbacks(), loggingOn=True)
            self.fmu = fmu
        self.used = True
        return self.fmu

    def _drop(self):
        """After an exception: the instance is left as simulate_fmu leaves it (not freed:
        an instance in the error state may refuse calls); the next run gets a new one."""
        self.fmu = None

    def close(self):
        if self.fmu is not None:
            try:
                _callbacks()  # our logger, whatever was instantiated in between
                self.fmu.freeInstance()
            except Exception:  # noqa: BLE001
                pass
            self.fmu = None

    def _simulate(self, start_values: dict, stop: float, duration: bool = False):
        """The FMI calls of simulate_fmu(stop_time=stop, output_interval=stop) for a
        co-simulation FMU; returns trajectory.duration or (metrics, diverged) after the step."""
        from fmpy.fmi2 import fmi2Discard, fmi2LastSuccessfulTime, fmi2Terminated
        from fmpy.fmi1 import FMICallException
        from fmpy.simulation import apply_start_values, settable_in_initialization_mode, settable_in_instantiated

        fmu, md = self._ready(), self.md
        fmu.setupExperiment(tolerance=None, startTime=0.0, stopTime=stop)
        left = apply_start_values(fmu, md, start_values, settable=settable_in_instantiated)
        fmu.enterInitializationMode()
        apply_start_values(fmu, md, left, settable=settable_in_initialization_mode)
        fmu.exitInitializationMode()
        self._sample(duration)  # simulate_fmu's first sample, at the start time
        t0, c0 = time.perf_counter(), time.process_time()
        try:
            fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=stop)
        except FMICallException as e:
            if e.status != fmi2Discard or not fmu.getBooleanStatus(fmi2Terminated):
                raise
            fmu.getRealStatus(fmi2LastSuccessfulTime)
        finally:
            self.fmu_s += time.perf_counter() - t0
            self.fmu_cpu_s += time.process_time() - c0
        out = self._sample(duration)
        fmu.terminate()
        return out

    def _sample(self, duration: bool):
        if duration:
            return self.fmu.getReal(self.duration_vr)[0]
        return self.fmu.getReal(self.real_out), self.fmu.getBoolean(self.bool_out)[0]

    # -- a run -----------------------------------------------------------------------------

    def run(self, index: int, start_values: dict, stop_time) -> dict:
        """Runs one scan; never raises: a problem becomes status "failed" with its message."""
        self.messages = messages = []
        _SINK[0] = messages
        if self.fmu is not None:
            _callbacks()  # our logger, whatever was instantiated in between
        out = empty_result(index)
        try:
            step = float(start_values.get("step", self.default_step))
            stop = stop_time
            if stop == "duration":
                stop = float(self._simulate(start_values, step, duration=True))
                messages.clear()
            n = max(1, round(float(stop) / step))
            stop = n * step  # a whole number of internal steps, as the native master does
            out["stop_time"] = stop
            metrics, diverged = self._simulate(start_values, stop)
            for m, x in zip(METRICS, metrics):
                out[m] = float(x)
            if bool(diverged):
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
            self._drop()
            out["status"] = "failed"
            messages.append(f"{type(e).__name__}: {e}")
        finally:
            _SINK[0] = None
        out["message"] = " | ".join(dict.fromkeys(messages))  # de-duplicated, in order
        return out
