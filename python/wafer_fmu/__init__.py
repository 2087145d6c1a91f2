"""The wafer-stage FMUs from Python.

* :func:`archive` / :func:`archives`: the platform's FMU archives (FMI 2.0 and 3.0) of the
  installed package, from any working directory; :func:`export` writes them anywhere.
* :func:`closed_loop`: trajectory, controller and any plant (the project's
  ``WaferStagePlant`` or a design team's own FMU, bound by a mapping with unit factors) in
  the native master, in this process; the traces as numpy arrays, those of ``wafer-fmu
  simulate`` bit for bit. :class:`Loop` is the same loop with its archives loaded once,
  for any number of runs. :func:`fmpy_loop` is the same loop written on fmpy, the
  independent reference.
* :mod:`wafer_fmu.assertions`: the loop's figures (RMS and peak error [m], the phase of the
  scan) and assertions that say them in a control engineer's words; the pytest plugin
  (:mod:`wafer_fmu.pytest_plugin`) gives them as fixtures.

Install with ``pip install .`` from the repository (maturin builds the extension
``wafer_fmu._native`` with the FMU library inside).
"""

from .archives import MODELS, archive, archives, export
from .loop import (COLUMNS, PLANT_KINDS, ROLES, Loop, WaferFmuError, choose_interface, closed_loop, fmpy_loop,
                   parse_map)

try:
    from ._native import GENERATION_TOOL, __version__
except ImportError:  # the source folder without the built extension (PYTHONPATH=python)
    __version__ = "0.1.0"
    GENERATION_TOOL = None

__all__ = ["COLUMNS", "GENERATION_TOOL", "Loop", "MODELS", "PLANT_KINDS", "ROLES", "WaferFmuError", "__version__",
           "archive", "archives", "choose_interface", "closed_loop", "export", "fmpy_loop", "parse_map"]
