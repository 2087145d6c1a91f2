"""Monte-Carlo and grid sweeps of the WaferStageTestbed FMU on Dask.

Run as ``PYTHONPATH=python python -m wafer_sweep.sweep --spec FILE.toml`` from the
repository root (see ``python/README.md``). Modules:

* :mod:`wafer_sweep.spec`: reads and validates a TOML spec, expands it into runs;
* :mod:`wafer_sweep.testbed`: one FMU instance (``fmpy.fmi2.FMU2Slave``) reused for every
  scan of a process, reset between runs, with the FMI calls of one ``fmpy.simulate_fmu``;
* :mod:`wafer_sweep.runner`: that instance in a child process, with a time limit per run;
* :mod:`wafer_sweep.worker`: the Dask task (a batch of runs on the worker's FMU child) and
  the worker plugin that installs the archive;
* :mod:`wafer_sweep.engine`: serial and Dask execution (batches sized from the measured
  cost of a run) with a progress line;
* :mod:`wafer_sweep.report`: ``sweep.csv`` (written as results arrive, read back by
  ``--resume``), the figures and the summary;
* :mod:`wafer_sweep.sweep`: the command line and :func:`run_study`.

The package imports nothing heavy on import (Dask workers load it to unpickle the runs);
the names below are loaded on first use.
"""

import sys
from importlib import import_module


def _worker_process() -> bool:
    """A Dask worker's own process (not a client's, nor one that also runs the scheduler)."""
    workers, scheduler = sys.modules.get("distributed.worker"), sys.modules.get("distributed.scheduler")
    return bool(workers is not None and workers.Worker._instances) and not (
        scheduler is not None and scheduler.Scheduler._instances)


# ``Client.upload_file`` (a sweep sending a new version of this package to a cluster) runs
# this file again on every worker (importlib.reload); the submodules that worker imported
# before are of the previous version and would stay in use. So they go: the FMU children
# they started are ended, and the next task imports the new ones (and extracts the archive
# again). On first import there is nothing to drop; a process that runs the client or the
# scheduler keeps its modules (they are the client's own).
_previous = [name for name in sys.modules if name.startswith(__name__ + ".")]
if _previous and _worker_process():
    _worker = sys.modules.get(__name__ + ".worker")
    if _worker is not None and hasattr(_worker, "close_runners"):
        _worker.close_runners()
    for _name in _previous:
        del sys.modules[_name]
        globals().pop(_name.rsplit(".", 1)[1], None)
del _previous

_EXPORTS = {
    "Run": "spec",
    "SpecError": "spec",
    "Study": "spec",
    "load_spec": "spec",
    "parse_spec": "spec",
    "run_serial": "engine",
    "run_dask": "engine",
    "csv_text": "report",
    "write_csv": "report",
    "run_study": "sweep",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name):
    if name in _EXPORTS:
        return getattr(import_module(f".{_EXPORTS[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
