"""The closed loop trajectory -> controller <-> plant, with any plant.

:func:`closed_loop` runs the loop in the native master (``wafer-fmu simulate``, the
extension ``wafer_fmu._native``) in this process; :func:`fmpy_loop` is the independent
reference, the same scheme written in Python on fmpy. Both follow exactly the master's
scheme (``crates/wafer-fmu-tools/src/master/mod.rs``), so they give the same traces for the same
archives and settings:

* parameters are set after instantiation, before ``setupExperiment``;
* the stop time is given or the trajectory's calculated parameter ``duration``;
* N = round(stop / h) steps; at every t_n = n h (n an integer) all outputs are read, the
  inputs are set from the outputs at t_n (Jacobi), and every FMU steps from t_n to t_n + h;
* the plant's variables are bound to the loop's roles by a mapping, each with a factor to
  SI units: the plant receives ``current x factor``; the controller receives
  ``position_measured x factor`` [m]; ``position x factor`` [m] is the stage's true
  position (default: the measured position). The result has both errors, named apart:
  ``error``, measured - reference (the sensor's error, Table 1's) and ``true_error``, true
  position - reference (the stage's error).

Every name and factor is checked before anything runs; a failure raises ``ValueError``
naming the thing and what was expected. An FMU that fails raises :class:`WaferFmuError`
with its message and the time.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Union

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

#: The loop's roles: (role, the causality it needs in the plant, meaning).
ROLES = (
    ("current", "input", "the controller's output [A]; the plant receives current x factor"),
    ("position_measured", "output", "the controller receives this output x factor [m]"),
    ("position", "output", "the true position x factor [m], for the true error (optional)"),
)

#: The mapping of the project's own WaferStagePlant.
OUR_MAP = {"current": "current", "position_measured": "position_measured", "position": "position"}

#: The columns of the result, as in ``wafer-fmu simulate --csv``.
COLUMNS = ("time", "reference", "measured", "position", "error", "true_error", "current")


#: A path of an archive.
PathLike = Union[str, "os.PathLike[str]"]

#: A progress callback: called with (k, steps), the communication point reached and the
#: number of steps of the run.
Progress = Callable[[int, int], Any]


class WaferFmuError(RuntimeError):
    """An FMU of the loop failed: ``message`` is what the master reported (the call, its
    status and what the FMU logged), ``time`` the communication point [s] where it happened
    (``None`` when it failed before the first step)."""

    def __init__(self, message: str, time: float | None = None):
        super().__init__(message)
        self.message = message
        self.time = time

    @classmethod
    def from_message(cls, message: str) -> "WaferFmuError":
        m = re.search(r"at t = ([-+0-9.eE]+) s", message)
        return cls(message, float(m.group(1)) if m else None)


@dataclass(frozen=True)
class Port:
    name: str
    factor: float = 1.0


def parse_map(mapping: Mapping[str, Any] | None) -> dict[str, Port]:
    """``{"current": "F*33.2554", "position_measured": ("x_mm", 0.001)}`` -> ports.

    A value is ``"NAME"``, ``"NAME*FACTOR"`` or ``(NAME, FACTOR)``. Roles left out keep the
    names of WaferStagePlant, except ``position``, which falls back to the measured
    position when a mapping is given without it.
    """
    roles = [r[0] for r in ROLES]
    given: dict[str, Port] = {}
    for role, target in (mapping or {}).items():
        if role not in roles:
            raise ValueError(f"map: unknown role {role!r}; expected one of {', '.join(roles)}")
        if isinstance(target, (tuple, list)):
            if len(target) != 2:
                raise ValueError(f"map[{role!r}] = {target!r}: expected (NAME, FACTOR)")
            name, factor = str(target[0]), target[1]
        else:
            text = str(target)
            name, _, f = text.partition("*")
            factor = f.strip() if f else 1.0
        try:
            factor = float(factor)
        except (TypeError, ValueError):
            raise ValueError(
                f"map[{role!r}] = {target!r}: factor {factor!r} is not a number; "
                "expected a finite number other than 0") from None
        if not (math.isfinite(factor) and factor != 0.0):
            raise ValueError(f"map[{role!r}] = {target!r}: factor {factor}; expected a finite number other than 0")
        name = name.strip()
        if not name:
            raise ValueError(f"map[{role!r}] = {target!r}: no variable name")
        given[role] = Port(name, factor)
    out = {r: given.get(r, Port(OUR_MAP[r])) for r in ("current", "position_measured")}
    if "position" in given:
        out["position"] = given["position"]
    elif not given:
        out["position"] = Port(OUR_MAP["position"])
    return out


def _listing(md, causality: str) -> str:
    names = [
        f"{v.name} ({v.type}{f' [{v.unit}]' if getattr(v, 'unit', None) else ''})"
        for v in md.modelVariables if v.causality == causality
    ]
    return ", ".join(names) or "none"


#: The plant kinds the loop takes: (FMI version, interface).
PLANT_KINDS = (("2.0", "cs"), ("2.0", "me"), ("3.0", "cs"), ("3.0", "me"))

#: The types a role may be bound to, per FMI version.
REAL_TYPES = {"2.0": ("Real",), "3.0": ("Float64", "Float32")}


def choose_interface(md, interface: str | None = None) -> str:
    """The interface of the plant the loop uses: ``interface`` ("cs" or "me") when the archive
    offers it; by default Co-Simulation when it has one, else Model Exchange."""
    offered = [k for k, x in (("cs", md.coSimulation), ("me", md.modelExchange)) if x is not None]
    names = {"cs": "Co-Simulation", "me": "Model Exchange"}
    if md.fmiVersion not in REAL_TYPES:
        raise ValueError(f"plant {md.modelName}: FMI {md.fmiVersion}; expected FMI 2.0 or 3.0")
    if not offered:
        raise ValueError(f"plant {md.modelName}: neither a CoSimulation nor a ModelExchange interface")
    if interface is None:
        return offered[0]
    if interface not in names:
        raise ValueError(f"plant_interface = {interface!r}; expected 'cs' or 'me'")
    if interface not in offered:
        raise ValueError(
            f"plant_interface = {interface!r}: the plant {md.modelName} has no {names[interface]} interface; "
            f"it offers {' and '.join(names[k] for k in offered)}")
    return interface


def check_plant(md, ports: dict[str, Port]) -> None:
    """Every mapped name present, a Real (FMI 3.0: Float64 or Float32), with the causality its
    role needs."""
    if md.fmiVersion not in REAL_TYPES:
        raise ValueError(f"plant {md.modelName}: FMI {md.fmiVersion}; expected FMI 2.0 or 3.0")
    types = REAL_TYPES[md.fmiVersion]
    kind = " or ".join(types)
    by_name = {v.name: v for v in md.modelVariables}
    lists = f"the plant's inputs: {_listing(md, 'input')}; its outputs: {_listing(md, 'output')}"
    for role, port in ports.items():
        want = next(r[1] for r in ROLES if r[0] == role)
        v = by_name.get(port.name)
        if v is None:
            raise ValueError(
                f"map {role}={port.name}: the plant {md.modelName} has no variable {port.name!r}; "
                f"role {role} needs a {kind} {want}; {lists}")
        if v.causality != want:
            raise ValueError(
                f"map {role}={port.name}: {port.name} is a {v.causality} of the plant; "
                f"role {role} needs a {kind} {want}; {lists}")
        if v.type not in types:
            raise ValueError(
                f"map {role}={port.name}: {port.name} is of type {v.type}; role {role} needs a {kind} {want}; {lists}")


def _wafer_fmu_binary(given) -> str:
    """The ``wafer-fmu`` command: ``given``, else ``$WAFER_FMU_BIN``, else on ``PATH``."""
    for cand in (given, os.environ.get("WAFER_FMU_BIN"), shutil.which("wafer-fmu")):
        if cand and Path(cand).is_file() and os.access(cand, os.X_OK):
            return str(cand)
    raise ValueError(
        "this plant runs in the native master, but no wafer-fmu binary was found: pass wafer_fmu=PATH, "
        "set WAFER_FMU_BIN or put wafer-fmu on PATH (cargo build --release: target/release/wafer-fmu)")


def _cli_loop(binary: str, controller: Path, trajectory: Path, plant: Path, ports: dict[str, Port],
                 values: dict[str, dict], interface: str, rtol, atol, step: float,
                 stop: float | None) -> dict[str, np.ndarray]:
    """The loop in the native master as a command (``wafer-fmu simulate --plant``), its CSV
    read back: for the plant kinds the master in this process does not load yet."""
    root = Path(tempfile.mkdtemp(prefix="wafer-fmu-loop-"))
    try:
        fmus = root / "fmus"
        fmus.mkdir()
        shutil.copy(controller, fmus / "WaferStageController.fmu")
        shutil.copy(trajectory, fmus / "ScanTrajectory.fmu")
        csv = root / "trace.csv"
        cmd = [binary, "simulate", "--fmus", str(fmus), "--plant", str(plant), "--plant-interface", interface,
               "--step", repr(float(step)), "--csv", str(csv)]
        if stop is not None:
            cmd += ["--stop", repr(float(stop))]
        for role, port in ports.items():
            cmd += ["--map", f"{role}={port.name}*{port.factor!r}"]
        for model in ("trajectory", "controller"):
            for k, v in values[model].items():
                cmd += ["--set", f"{model}.{k}={v}"]
        for k, v in values["plant"].items():
            cmd += ["--plant-set", f"{k}={v}"]
        if rtol is not None:
            cmd += ["--plant-rtol", repr(float(rtol))]
        if atol is not None:
            cmd += ["--plant-atol", repr(float(atol))]
        p = subprocess.run(cmd, capture_output=True, text=True)
        if p.returncode != 0:
            err = p.stderr.strip().removeprefix("error: ")
            if err.startswith(("--map", "--set", "--plant-set", "--plant ")):
                raise ValueError(err)
            raise WaferFmuError.from_message(f"the native master failed (exit {p.returncode}): {err}")
        data = np.loadtxt(csv, delimiter=",", skiprows=1, ndmin=2)
    finally:
        shutil.rmtree(root, ignore_errors=True)
    return {name: data[:, i] for i, name in enumerate(COLUMNS)}


class _Slave:
    def __init__(self, path: Path, name: str, root: Path):
        self.md = read_model_description(str(path))
        self.dir = extract(str(path), unzipdir=str(root / name))
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.dir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate()
        self.running = False

    def vr(self, name: str) -> int:
        if name not in self.vars:
            raise ValueError(f"{self.md.modelName} has no variable {name!r}")
        return self.vars[name].valueReference

    def set(self, name: str, value) -> None:
        v = self.vars.get(name)
        if v is None:
            params = ", ".join(n for n, x in self.vars.items() if x.causality in ("parameter", "input"))
            raise ValueError(f"{self.md.modelName} has no variable {name!r}; its parameters and inputs: {params}")
        if v.causality not in ("parameter", "input"):
            raise ValueError(f"{self.md.modelName}.{name} is a {v.causality}; expected a parameter or an input")
        if v.type == "Real":
            self.fmu.setReal([v.valueReference], [float(value)])
        elif v.type == "Enumeration":
            if isinstance(value, str):
                items = {i.name: int(i.value) for i in v.declaredType.items}
                if value not in items:
                    raise ValueError(f"{self.md.modelName}.{name}: {value!r} is none of {sorted(items)}")
                value = items[value]
            self.fmu.setInteger([v.valueReference], [int(value)])
        elif v.type == "Integer":
            self.fmu.setInteger([v.valueReference], [int(value)])
        elif v.type == "Boolean":
            self.fmu.setBoolean([v.valueReference], [value in (True, 1, "true")])
        else:
            raise ValueError(f"{self.md.modelName}.{name}: type {v.type} cannot be set here")

    def close(self) -> None:
        try:
            if self.running:
                self.fmu.terminate()
        except Exception:
            pass
        self.fmu.freeInstance()


def _split_start_values(start_values: Mapping[str, Any] | None) -> dict[str, dict]:
    out: dict[str, dict] = {"trajectory": {}, "controller": {}, "plant": {}}
    for key, value in (start_values or {}).items():
        if isinstance(value, dict) and key in out:
            out[key].update(value)
            continue
        model, _, name = key.partition(".")
        if model not in out or not name:
            raise ValueError(
                f"start_values: {key!r}; expected 'trajectory.NAME', 'controller.NAME' or 'plant.NAME' "
                "(or a dict per model)")
        out[model][name] = value
    return out


def _value_text(value: Any) -> str:
    """A start value as ``wafer-fmu simulate --set`` reads it (floats in full precision)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


@dataclass
class _Prepared:
    controller: Path
    plant: Path
    trajectory: Path
    ports: dict[str, Port]
    md: Any
    interface: str
    values: dict[str, dict]


def _prepare(controller: PathLike, plant: PathLike, trajectory: PathLike | None, map: Mapping[str, Any] | None,
             start_values: Mapping[str, Any] | None, step: float, stop: float | None,
             plant_interface: str | None, plant_rtol: float | None, plant_atol: float | None) -> _Prepared:
    """Every check of :func:`closed_loop` before anything runs (``ValueError``)."""
    controller = Path(controller)
    plant = Path(plant)
    trajectory = Path(trajectory) if trajectory is not None else controller.with_name("ScanTrajectory.fmu")
    _check_step_stop(step, stop)
    for p in (controller, plant, trajectory):
        if not p.is_file():
            raise ValueError(f"no FMU at {p}")
    ports = parse_map(map)
    md = read_model_description(str(plant))
    check_plant(md, ports)
    interface = choose_interface(md, plant_interface)
    values = _split_start_values(start_values)
    for name, tol in (("plant_rtol", plant_rtol), ("plant_atol", plant_atol)):
        if tol is not None and not (isinstance(tol, (int, float)) and math.isfinite(tol) and tol > 0):
            raise ValueError(f"{name} = {tol!r}; expected a finite number > 0")
    if (md.fmiVersion, interface) == ("2.0", "cs") and (plant_rtol is not None or plant_atol is not None):
        raise ValueError("plant_rtol and plant_atol apply to a Model Exchange plant; this plant runs as "
                         "Co-Simulation")
    return _Prepared(controller, plant, trajectory, ports, md, interface, values)


def _load_native():
    try:
        from . import _native
    except ImportError:
        return None
    return _native


class _ProgressLine:
    """``progress=True``: one line on stderr, rewritten as the scan goes."""

    def __init__(self, step: float):
        self.step = step

    def __call__(self, k: int, steps: int) -> None:
        end = "\n" if k == steps else ""
        sys.stderr.write(f"\rclosed loop: t = {k * self.step:.3f} s of {steps * self.step:.3f} s "
                         f"({100.0 * k / max(steps, 1):5.1f} %){end}")
        sys.stderr.flush()


def _loop_folder(prep: _Prepared) -> tuple[Path, Path | None]:
    """A folder holding the controller and trajectory as the native master names them: the
    controller's own when they are there, else a temporary copy (the second value, to remove)."""
    fmus = prep.controller.parent
    if prep.controller.name == "WaferStageController.fmu" and prep.trajectory == fmus / "ScanTrajectory.fmu":
        return fmus, None
    tmp = Path(tempfile.mkdtemp(prefix="wafer-fmu-loop-"))
    shutil.copy(prep.controller, tmp / "WaferStageController.fmu")
    shutil.copy(prep.trajectory, tmp / "ScanTrajectory.fmu")
    return tmp, tmp


def _map_args(ports: dict[str, Port]) -> list[str]:
    return [f"{role}={port.name}*{port.factor!r}" for role, port in ports.items()]


def _set_args(values: dict[str, dict]) -> tuple[list[str], list[str]]:
    """(--set entries of the trajectory and controller, --plant-set entries of the plant)."""
    return ([f"{model}.{k}={_value_text(v)}" for model in ("trajectory", "controller") for k, v in values[model].items()],
            [f"{k}={_value_text(v)}" for k, v in values["plant"].items()])


def _check_step_stop(step: float, stop: float | None) -> None:
    if not (isinstance(step, (int, float)) and math.isfinite(step) and step > 0):
        raise ValueError(f"step = {step!r}; expected a finite number > 0 [s]")
    if stop is not None and not (isinstance(stop, (int, float)) and math.isfinite(stop) and stop > 0):
        raise ValueError(f"stop = {stop!r}; expected a finite number > 0 [s]")


def _run_native(native, call: Callable[[Callable[[int, int], None]], dict], step: float,
                progress: bool | Progress | None) -> dict[str, np.ndarray]:
    """``call(observe)`` (a run of ``wafer_fmu._native``) with Ctrl-C and the progress
    callback handled, its columns as numpy arrays."""
    callback = _ProgressLine(step) if progress is True else (progress or None)
    # Ctrl-C: while the loop runs, SIGINT only raises a flag, and the master's check every
    # 500 communication points raises KeyboardInterrupt there; so a plant that runs Python
    # code (pythonfmu) is never interrupted inside its own doStep.
    interrupted: list[bool] = []

    def observe(k: int, steps: int) -> None:
        if interrupted:
            raise KeyboardInterrupt
        if callback is not None:
            callback(k, steps)

    previous = None
    if threading.current_thread() is threading.main_thread() and \
            signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        previous = signal.signal(signal.SIGINT, lambda signum, frame: interrupted.append(True))
    try:
        cols = call(observe)
    except native.WaferFmuError as e:
        raise WaferFmuError.from_message(str(e)) from None
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)
    return {name: np.frombuffer(cols[name], dtype="<f8").copy() for name in COLUMNS}


def _in_process(native, prep: _Prepared, step: float, stop: float | None, progress: bool | Progress | None,
                plant_rtol: float | None = None, plant_atol: float | None = None) -> dict[str, np.ndarray]:
    """The loop in the native master in this process (``wafer_fmu._native.simulate``)."""
    fmus, tmp = _loop_folder(prep)
    sets, plant_sets = _set_args(prep.values)
    try:
        return _run_native(native, lambda observe: native.simulate(
            str(fmus), plant=str(prep.plant), map=_map_args(prep.ports), set=sets, plant_set=plant_sets,
            step=float(step), stop=None if stop is None else float(stop), progress=observe,
            plant_interface=prep.interface, plant_rtol=None if plant_rtol is None else float(plant_rtol),
            plant_atol=None if plant_atol is None else float(plant_atol)), step, progress)
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)


class Loop:
    """The closed loop with its archives loaded once: trajectory, controller and any plant
    (FMI 2.0 or 3.0, Co-Simulation or Model Exchange), bound by a mapping.

    Opening checks the plant and its mapping as :func:`closed_loop` does (``ValueError``),
    unpacks the three archives and loads their binaries, once. Each :meth:`run`
    instantiates the FMUs from them, sets that run's start values and runs the loop in the
    native master in this process: its traces are those of :func:`closed_loop` and of
    ``wafer-fmu simulate`` with the same settings, bit for bit, without the archives'
    unpacking and loading per run. For a loop of runs (a study, a test suite's cases)::

        loop = Loop(plant="Stage.fmu", map={"current": "F*33.2554", "position_measured": "x_mm*0.001",
                                             "position": "x_mm*0.001"})
        for m in (9.0, 10.0, 11.0):
            r = loop.run({"controller.algorithm": "PID", "plant.m_kg": m})

    Parameters are those of :func:`closed_loop` that say what the loop is (``plant``,
    ``map``, ``controller``, ``trajectory``, ``plant_interface``, ``plant_rtol``,
    ``plant_atol``); :meth:`run` takes those of a run. Needs the built extension
    (``pip install .``). Runs on one ``Loop`` take turns; threads that run at the same time
    each open their own.
    """

    def __init__(self, plant: PathLike = "dist/WaferStagePlant.fmu", map: Mapping[str, Any] | None = None,
                 controller: PathLike = "dist/WaferStageController.fmu", trajectory: PathLike | None = None,
                 plant_interface: str | None = None, plant_rtol: float | None = None,
                 plant_atol: float | None = None):
        prep = _prepare(controller, plant, trajectory, map, None, 1e-3, None, plant_interface, plant_rtol,
                        plant_atol)
        native = _load_native()
        if native is None or not hasattr(native, "Loop"):
            raise ImportError("wafer_fmu.Loop runs in the native master: it needs the built extension "
                              "wafer_fmu._native (pip install . from the repository)")
        self._native = native
        fmus, tmp = _loop_folder(prep)
        try:
            self._loop = native.Loop(str(fmus), plant=str(prep.plant), map=_map_args(prep.ports),
                                     plant_interface=prep.interface,
                                     plant_rtol=None if plant_rtol is None else float(plant_rtol),
                                     plant_atol=None if plant_atol is None else float(plant_atol))
        finally:
            if tmp is not None:
                shutil.rmtree(tmp, ignore_errors=True)
        self.plant = prep.plant
        self.ports = prep.ports
        self.interface = prep.interface
        self.model_name = prep.md.modelName

    def run(self, start_values: Mapping[str, Any] | None = None, step: float = 1e-3, stop: float | None = None,
            progress: bool | Progress | None = None) -> dict[str, np.ndarray]:
        """One run: ``start_values`` as :func:`closed_loop` takes them (``{"controller.algorithm":
        "PID", "plant.m_kg": 12.0}`` or a dict per model), the step and stop time [s] and the
        progress callback. Returns the columns of :func:`closed_loop` (:data:`COLUMNS`).
        A bad start value raises ``ValueError`` and an FMU's failure :class:`WaferFmuError`;
        the loop stays usable for the next run."""
        _check_step_stop(step, stop)
        sets, plant_sets = _set_args(_split_start_values(start_values))
        return _run_native(self._native, lambda observe: self._loop.run(
            set=sets, plant_set=plant_sets, step=float(step), stop=None if stop is None else float(stop),
            progress=observe), step, progress)

    def metrics(self, start_values: Mapping[str, Any] | None = None, step: float = 1e-3,
                stop: float | None = None) -> dict[str, float]:
        """One run as :meth:`run`, its figures only: the experiment's metrics of the scan
        (docs/model.md §7), computed by the native master from the trace: ``rms_error``,
        ``peak_error`` (measured - reference) and ``rms_true_error``, ``peak_true_error``
        (true position - reference) [m], ``peak_time`` [s], ``peak_in_transition``, ``ma``,
        ``msd`` [m], ``settling_time`` [s] (inf: never settles), ``rms_current``,
        ``peak_current``, ``chattering`` [A], ``saturation_duty`` and ``stop_time`` [s], the
        last communication point. ``rms_error`` and the other figures of ``wafer-fmu
        simulate``'s summary line are its numbers, bit for bit."""
        _check_step_stop(step, stop)
        sets, plant_sets = _set_args(_split_start_values(start_values))
        try:
            out = self._loop.run(set=sets, plant_set=plant_sets, step=float(step),
                                 stop=None if stop is None else float(stop))
        except self._native.WaferFmuError as e:
            raise WaferFmuError.from_message(str(e)) from None
        return dict(out["metrics"])

    def margins(self, start_values: Mapping[str, Any] | None = None, response: str | None = None) -> dict:
        """PID's margins on this loop's plant with the plant's start values of
        ``start_values`` (``plant.NAME``) and PID's own (``controller.NAME``), at standstill,
        as ``wafer-fmu analyze --plant`` computes them: ``phase_margin_deg``,
        ``crossover_hz`` (the gain crossover of that margin), ``gain_margin_db``, ``ms``
        (``None`` where the loop has no such crossing) and ``response``, where the plant's
        response came from (``"linearised"`` by its directional derivatives or central
        differences, or ``"measured"`` through the FMU by a multisine; ``response`` chooses,
        by default as ``analyze`` does). The trajectory's values and ``controller.algorithm``
        play no part and are left out."""
        values = _split_start_values(start_values)
        controller = {k: v for k, v in values["controller"].items() if k != "algorithm"}
        sets, plant_sets = _set_args({"trajectory": {}, "controller": controller, "plant": values["plant"]})
        try:
            return dict(self._loop.margins(set=sets, plant_set=plant_sets, response=response))
        except self._native.WaferFmuError as e:
            raise WaferFmuError.from_message(str(e)) from None

    def summary(self) -> str:
        """What runs the plant, in words (``"StiffStage, FMI 3.0 Model Exchange (integrated by ...)"``)."""
        return self._loop.plant_summary()

    def __repr__(self) -> str:
        return f"Loop(plant={str(self.plant)!r}, {self.model_name}, {self.interface})"


def closed_loop(controller: PathLike = "dist/WaferStageController.fmu", plant: PathLike = "dist/WaferStagePlant.fmu",
                trajectory: PathLike | None = None, map: Mapping[str, Any] | None = None,
                start_values: Mapping[str, Any] | None = None, step: float = 1e-3, stop: float | None = None,
                plant_interface: str | None = None, plant_rtol: float | None = None,
                plant_atol: float | None = None, wafer_fmu: str | None = None,
                progress: bool | Progress | None = None) -> dict[str, np.ndarray]:
    """Runs the closed loop in the native master, in this process, and returns its traces
    as numpy arrays: those of ``wafer-fmu simulate`` with the same archives and settings,
    bit for bit.

    Parameters
    ----------
    controller, plant, trajectory : path of the archives (``trajectory`` defaults to
        ``ScanTrajectory.fmu`` beside the controller; :func:`wafer_fmu.archive` gives the
        package's). ``plant`` may be an FMI 2.0 or 3.0 FMU, Co-Simulation or Model
        Exchange (the project's ``WaferStagePlant``, a pythonfmu plant, a Modelica tool's
        Model Exchange export, ...); it runs in the native master inside this process,
        which integrates a Model Exchange plant itself (DOPRI5 / DOP853 / Radau IIA, with the standard's event
        handling). Without the built extension (the source folder on ``PYTHONPATH``) an FMI
        2.0 Co-Simulation plant runs in :func:`fmpy_loop` and the other kinds in the
        ``wafer-fmu simulate --plant`` command.
    map : the plant's variables for the roles ``current``, ``position_measured`` and
        ``position``: ``{"current": "F*33.2554", "position_measured": "x_mm*0.001"}``
        (``NAME*FACTOR`` or ``(NAME, FACTOR)``: the plant receives ``current [A] x FACTOR``,
        the loop takes ``output x FACTOR`` [m]). Default: WaferStagePlant's names.
    start_values : ``{"controller.algorithm": "PID", "plant.m_kg": 12.0}`` or
        ``{"controller": {...}, "plant": {...}, "trajectory": {...}}``, in the units of the
        FMUs' variables.
    step : the communication step h [s].
    stop : the stop time [s]; default: the trajectory's ``duration``.
    plant_interface : "cs" or "me" for an archive with both interfaces; default:
        Co-Simulation when the archive has it, else Model Exchange.
    plant_rtol, plant_atol : the relative and absolute tolerances of the native master's
        integrator for a Model Exchange plant (default: the master's, see ``wafer-fmu
        simulate --help``).
    wafer_fmu : without the built extension, the ``wafer-fmu`` binary for the plant kinds
        that run as the command (default: ``$WAFER_FMU_BIN``, then ``wafer-fmu`` on
        ``PATH``).
    progress : ``True`` for a progress line on stderr, or a callable ``f(k, steps)`` called
        every 500 communication points and at the end (an exception it raises stops the
        run and propagates).

    Returns
    -------
    dict with the columns ``time`` [s], ``reference``, ``measured``, ``position``,
    ``error`` (measured - reference: the error as the sensor reads it, Table 1's),
    ``true_error`` (position - reference: the stage's true error; the same as ``error``
    without a ``position`` mapping) [m] and ``current`` [A], one row per communication
    point, in SI units after the mapping: the same as ``wafer-fmu simulate --csv``.

    Raises
    ------
    ValueError
        a bad mapping, start value, step, stop time or tolerance (before anything runs).
    WaferFmuError
        an FMU failed (``.message``: the FMU's message, ``.time``: when [s]).
    KeyboardInterrupt
        Ctrl-C during the run (checked every 500 communication points).

    Examples
    --------
    >>> from wafer_fmu import archive, closed_loop                 # doctest: +SKIP
    >>> r = closed_loop(controller=archive("WaferStageController"), plant="Stage.fmu",
    ...                 map={"current": "F*33.2554", "position_measured": "x_mm*0.001"})
    >>> float((r["error"] ** 2).mean() ** 0.5)                      # RMS error [m]
    >>> float(abs(r["true_error"]).max())                           # peak true error [m]
    """
    prep = _prepare(controller, plant, trajectory, map, start_values, step, stop, plant_interface,
                    plant_rtol, plant_atol)
    native = _load_native()
    if native is not None:
        return _in_process(native, prep, step, stop, progress, plant_rtol, plant_atol)
    # The source folder without the built extension (PYTHONPATH=python): the fmpy loop for an
    # FMI 2.0 Co-Simulation plant, the wafer-fmu command for every other kind.
    if (prep.md.fmiVersion, prep.interface) == ("2.0", "cs"):
        return fmpy_loop(prep.controller, prep.plant, prep.trajectory, map, start_values, step, stop)
    return _cli_loop(_wafer_fmu_binary(wafer_fmu), prep.controller, prep.trajectory, prep.plant, prep.ports,
                     prep.values, prep.interface, plant_rtol, plant_atol, step, stop)


def fmpy_loop(controller: PathLike = "dist/WaferStageController.fmu", plant: PathLike = "dist/WaferStagePlant.fmu",
              trajectory: PathLike | None = None, map: Mapping[str, Any] | None = None,
              start_values: Mapping[str, Any] | None = None, step: float = 1e-3,
              stop: float | None = None) -> dict[str, np.ndarray]:
    """The closed loop written in Python on fmpy (FMI 2.0 Co-Simulation FMUs): the
    independent reference of :func:`closed_loop`, same parameters, same columns, same
    values bit for bit (and about 18 times slower)."""
    prep = _prepare(controller, plant, trajectory, map, start_values, step, stop, None, None, None)
    if (prep.md.fmiVersion, prep.interface) != ("2.0", "cs"):
        raise ValueError(f"fmpy_loop runs an FMI 2.0 Co-Simulation plant; {prep.plant} is FMI {prep.md.fmiVersion} "
                         f"{prep.interface.upper()}: use closed_loop")
    controller, plant, trajectory = prep.controller, prep.plant, prep.trajectory
    ports, values = prep.ports, prep.values
    root = Path(tempfile.mkdtemp(prefix="wafer-fmu-loop-"))
    slaves = []
    try:
        traj = _Slave(trajectory, "trajectory", root)
        slaves.append(traj)
        ctrl = _Slave(controller, "controller", root)
        slaves.append(ctrl)
        plnt = _Slave(plant, "plant", root)
        slaves.append(plnt)
        for s, model in ((traj, "trajectory"), (ctrl, "controller"), (plnt, "plant")):
            for k, v in values[model].items():
                s.set(k, v)
        if stop is None:
            traj.fmu.setupExperiment(startTime=0.0)
            traj.fmu.enterInitializationMode()
            stop = traj.fmu.getReal([traj.vr("duration")])[0]
            traj.fmu.reset()
            for k, v in values["trajectory"].items():
                traj.set(k, v)
        n_steps = int(round(stop / step))
        for s in slaves:
            s.fmu.setupExperiment(startTime=0.0, stopTime=n_steps * step)
            s.fmu.enterInitializationMode()
            s.fmu.exitInitializationMode()
            s.running = True

        true_pos = ports.get("position", ports["position_measured"])
        r_vr = [traj.vr(n) for n in ("position", "velocity", "acceleration")]
        y_vr = [plnt.vr(ports["position_measured"].name), plnt.vr(true_pos.name)]
        y_f = (ports["position_measured"].factor, true_pos.factor)
        u_vr = [ctrl.vr("current")]
        c_in = [ctrl.vr(n) for n in ("position_measured", "reference_position", "reference_velocity",
                                     "reference_acceleration")]
        p_in = [plnt.vr(ports["current"].name)]
        f_u = ports["current"].factor

        rows = np.empty((n_steps + 1, len(COLUMNS)))
        for n in range(n_steps + 1):
            t = n * step
            r = traj.fmu.getReal(r_vr)
            y_raw = plnt.fmu.getReal(y_vr)
            for name, x in zip((ports["position_measured"].name, true_pos.name), y_raw):
                if not math.isfinite(x):
                    raise WaferFmuError(f"at t = {t} s, the plant's output {name} = {x} is not finite", t)
            y = (y_raw[0] * y_f[0], y_raw[1] * y_f[1])
            u = ctrl.fmu.getReal(u_vr)
            rows[n] = (t, r[0], y[0], y[1], y[0] - r[0], y[1] - r[0], u[0])
            if n == n_steps:
                break
            ctrl.fmu.setReal(c_in, [y[0], r[0], r[1], r[2]])
            plnt.fmu.setReal(p_in, [u[0] * f_u])
            traj.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=step)
            ctrl.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=step)
            try:
                plnt.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=step)
            except Exception as e:
                raise WaferFmuError(f"at t = {t} s, the plant's doStep failed: {e}", t) from e
    finally:
        for s in reversed(slaves):
            s.close()
        shutil.rmtree(root, ignore_errors=True)
    return {name: rows[:, i] for i, name in enumerate(COLUMNS)}
