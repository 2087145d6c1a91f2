"""The wafer-stage FMUs from Python: :func:`closed_loop` runs trajectory, controller and
any plant (the project's ``WaferStagePlant`` or a design team's own FMU, bound by a
mapping with unit factors) in fmpy, and returns the traces as numpy arrays: the same
result as ``wafer-fmu simulate`` for the same archives.

Use it from the repository root with ``PYTHONPATH=python`` (see the README's section
"Your own plant in the loop").
"""

from .loop import COLUMNS, PLANT_KINDS, ROLES, choose_interface, closed_loop, parse_map

__all__ = ["COLUMNS", "PLANT_KINDS", "ROLES", "choose_interface", "closed_loop", "parse_map"]
