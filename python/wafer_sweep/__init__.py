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

from importlib import import_module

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
