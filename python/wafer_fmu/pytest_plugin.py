"""The pytest plugin of the installed package (entry point ``pytest11``: ``wafer_fmu``).

A design team's test suite gets, without copying code:

* ``wafer_archives`` / ``wafer_archives3``: model identifier -> path of the package's FMI
  2.0 / 3.0 archives for this platform (session);
* ``wafer_plant``, ``wafer_map``, ``wafer_plant_values``, ``wafer_cases``: the team's plant,
  its mapping to the loop's roles, its start values and what "Case 1" and "Case 2" mean for
  it. Each reads the ini options of the same names (``[tool.pytest.ini_options]``:
  ``wafer_plant = "plants/Stage.fmu"``, ``wafer_map = ["current=F*33.2554",
  "position_measured=x_mm*0.001"]``, paths relative to the ini file); a conftest may
  override any of them as a fixture. Default: the project's ``WaferStagePlant``;
* ``wafer_loop``: a :class:`wafer_fmu.Loop` of the package's trajectory and controller
  with that plant, its archives loaded once for the session;
* ``closed_loop_runner``: ``run(algorithm="ANN_FSA", case=2, **start_values)`` runs the
  loop with that plant on ``wafer_loop`` (in the native master, in process) and returns a
  :class:`LoopRun`, with its figures and assertions (``run(...).assert_rms_below(2.0)``
  [um]; ``error="true"`` for the stage's true error instead of the measured one);
* ``wafer_assert``: the module :mod:`wafer_fmu.assertions`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from . import assertions
from .archives import archives
from .loop import Loop

#: Case 1 and Case 2 of the project's plant: no extra disturbance, and a 1 Hz disturbance
#: of 0.03 m/s^2 (the paper's experiment).
OUR_CASES: dict[int, dict[str, Any]] = {
    1: {"plant.disturbance_amplitude": 0.0},
    2: {"plant.disturbance_amplitude": 0.03, "plant.disturbance_frequency": 1.0},
}


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addini("wafer_plant", "the plant FMU of the closed-loop fixtures (default: the project's WaferStagePlant)")
    parser.addini("wafer_map", "ROLE=NAME[*FACTOR] entries binding the plant to the loop", type="linelist")
    parser.addini("wafer_plant_values", "NAME=VALUE start values of the plant", type="linelist")
    parser.addini("wafer_case2", "NAME=VALUE start values of the plant in Case 2 (Case 1: none)", type="linelist")


def _pairs(lines: list[str], option: str) -> dict[str, str]:
    out = {}
    for line in lines:
        name, sep, value = line.partition("=")
        if not sep or not name.strip():
            raise pytest.UsageError(f"ini option {option}: {line!r}; expected NAME=VALUE")
        out[name.strip()] = value.strip()
    return out


def _number(text: str) -> Any:
    try:
        return float(text)
    except ValueError:
        return text


@dataclass(repr=False)
class LoopRun:
    """One closed-loop run: its settings, its trace (SI units) and its figures. Its repr is
    one line (``LoopRun(ANN_FSA, Case 1, 6797 samples, RMS 1.79 um, peak 4.61 um)``), so a
    failing assertion's report shows the run, not its arrays; the ``assert_*`` methods hide
    their own frames (``__tracebackhide__``), so the report points at the test's line."""

    algorithm: str
    case: int
    trace: dict[str, np.ndarray]
    start_values: dict[str, Any] = field(default_factory=dict)

    def __repr__(self) -> str:
        n = len(self.trace.get("time", ()))
        f = self.figures
        return (f"LoopRun({self.algorithm}, Case {self.case}, {n} samples, RMS {f.rms_error * 1e6:.3g} um, "
                f"peak {f.peak_error * 1e6:.3g} um, true-error RMS {self.true_rms_um:.3g} um)")

    @property
    def figures(self) -> assertions.Figures:
        return assertions.figures(self.trace)

    @property
    def rms_um(self) -> float:
        """RMS tracking error [um]."""
        return self.figures.rms_error * 1e6

    @property
    def peak_um(self) -> float:
        """Largest |tracking error| [um]."""
        return self.figures.peak_error * 1e6

    @property
    def true_rms_um(self) -> float:
        """RMS of the stage's true error, true position - reference [um]."""
        return assertions.figures(self.trace, error="true").rms_error * 1e6

    @property
    def true_peak_um(self) -> float:
        """Largest |true position - reference| [um]."""
        return assertions.figures(self.trace, error="true").peak_error * 1e6

    def _context(self, e: AssertionError) -> AssertionError:
        return AssertionError(f"{self.algorithm}, Case {self.case}: {e}")

    def assert_rms_below(self, limit_um: float, start: float | None = None, stop: float | None = None,
                         error: str = "measured"):
        """Fails unless the RMS error (``error``: "measured" or "true") is at most
        ``limit_um`` [um] (over ``[start, stop]`` [s])."""
        __tracebackhide__ = True
        try:
            return assertions.assert_rms_below(self.trace, limit_um, start, stop, error)
        except AssertionError as e:
            raise self._context(e) from None

    def assert_peak_below(self, limit_um: float, start: float | None = None, stop: float | None = None,
                          error: str = "measured"):
        """Fails unless the largest |error| (``error``: "measured" or "true") is at most
        ``limit_um`` [um]."""
        __tracebackhide__ = True
        try:
            return assertions.assert_peak_below(self.trace, limit_um, start, stop, error)
        except AssertionError as e:
            raise self._context(e) from None

    def assert_current_below(self, limit_a: float):
        """Fails unless |current| stays within ``limit_a`` [A]."""
        __tracebackhide__ = True
        try:
            return assertions.assert_current_below(self.trace, limit_a)
        except AssertionError as e:
            raise self._context(e) from None


@pytest.fixture(scope="session")
def wafer_archives() -> dict[str, Path]:
    """Model identifier -> the package's FMI 2.0 archive for this platform."""
    return archives(2)


@pytest.fixture(scope="session")
def wafer_archives3() -> dict[str, Path]:
    """Model identifier -> the package's FMI 3.0 archive for this platform."""
    return archives(3)


@pytest.fixture(scope="session")
def wafer_plant(pytestconfig: pytest.Config, wafer_archives) -> Path:
    """The plant of the loop: ini option ``wafer_plant`` (relative to the ini file), else the
    project's WaferStagePlant."""
    given = pytestconfig.getini("wafer_plant")
    if not given:
        return wafer_archives["WaferStagePlant"]
    path = Path(given)
    if not path.is_absolute():
        path = Path(pytestconfig.rootpath if pytestconfig.inipath is None else pytestconfig.inipath.parent) / path
    if not path.is_file():
        raise pytest.UsageError(f"ini option wafer_plant = {given}: no FMU at {path}")
    return path


@pytest.fixture(scope="session")
def wafer_map(pytestconfig: pytest.Config) -> dict[str, str] | None:
    """The plant's mapping, role -> ``NAME*FACTOR`` (ini option ``wafer_map``; default: the
    names of WaferStagePlant)."""
    lines = pytestconfig.getini("wafer_map")
    return _pairs(lines, "wafer_map") if lines else None


@pytest.fixture(scope="session")
def wafer_plant_values(pytestconfig: pytest.Config) -> dict[str, Any]:
    """The plant's start values, NAME -> value (ini option ``wafer_plant_values``)."""
    return {k: _number(v) for k, v in _pairs(pytestconfig.getini("wafer_plant_values"), "wafer_plant_values").items()}


@pytest.fixture(scope="session")
def wafer_cases(pytestconfig: pytest.Config) -> dict[int, dict[str, Any]]:
    """Case number -> start values (``"plant.NAME": value``) of that case: the ini option
    ``wafer_case2`` for a plant of one's own, else the project's cases (:data:`OUR_CASES`)."""
    case2 = pytestconfig.getini("wafer_case2")
    if case2 or pytestconfig.getini("wafer_plant"):
        return {1: {}, 2: {f"plant.{k}": _number(v) for k, v in _pairs(case2, "wafer_case2").items()}}
    return OUR_CASES


@pytest.fixture(scope="session")
def wafer_loop(wafer_archives, wafer_plant, wafer_map) -> Loop:
    """The package's trajectory and controller with the team's plant as a
    :class:`wafer_fmu.Loop`: the archives unpacked and loaded once for the session,
    ``wafer_loop.run(start_values)`` per run."""
    return Loop(plant=wafer_plant, map=wafer_map, controller=wafer_archives["WaferStageController"],
                trajectory=wafer_archives["ScanTrajectory"])


@pytest.fixture(scope="session")
def closed_loop_runner(wafer_loop, wafer_plant_values, wafer_cases):
    """``run(algorithm="ANN_FSA", case=1, step=1e-3, stop=None, **start_values)`` -> :class:`LoopRun`:
    the package's trajectory and controller with the team's plant, in the native master, on
    ``wafer_loop`` (its archives loaded once).
    Keyword start values name ``controller.X``, ``plant.X`` or ``trajectory.X`` with ``__``
    for the dot (``plant__m_kg=12.0``); runs are cached per settings for the session."""
    cache: dict[tuple, LoopRun] = {}

    def run(algorithm: str = "ANN_FSA", case: int = 1, step: float = 1e-3, stop: float | None = None,
            **start_values: Any) -> LoopRun:
        if case not in wafer_cases:
            raise ValueError(f"case {case!r}: expected one of {sorted(wafer_cases)}")
        values: dict[str, Any] = {f"plant.{k}": v for k, v in wafer_plant_values.items()}
        values.update(wafer_cases[case])
        values.update({k.replace("__", ".", 1): v for k, v in start_values.items()})
        values["controller.algorithm"] = algorithm.replace("-", "_")
        key = (algorithm, case, step, stop, tuple(sorted((k, repr(v)) for k, v in values.items())))
        if key not in cache:
            trace = wafer_loop.run(values, step=step, stop=stop)
            cache[key] = LoopRun(algorithm, case, trace, values)
        return cache[key]

    return run


@pytest.fixture(scope="session")
def wafer_assert():
    """The module :mod:`wafer_fmu.assertions` (``wafer_assert.assert_rms_below(trace, 2.0)``)."""
    return assertions


