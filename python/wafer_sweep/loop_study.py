"""Studies on a plant of one's own: the project's trajectory and controller with any plant
FMU (FMI 2.0 or 3.0, Co-Simulation or Model Exchange) in the native master, the same loop
as ``wafer-fmu simulate --plant``.

A spec with ``plant = ...`` is such a study (the other keys as for the testbed, see
:mod:`wafer_sweep.spec`)::

    plant = "Stage.fmu"                      # relative to the current directory
    map = ["current=F_cmd_N*33.2554", "position_measured=x_meas_mm*0.001", "position=x_mm*0.001"]
    plant_interface = "me"                   # optional: cs or me (as --plant-interface)
    plant_rtol = 1e-11                       # optional: the Model Exchange integrator's tolerances
    plant_atol = 1e-13
    fmus = "dist"                            # optional: the folder of ScanTrajectory.fmu and
                                             # WaferStageController.fmu (default: the package's)
    controllers = ["PID", "ANN-FSA"]
    stop_time = 2.0                          # s, or "duration" (default: the trajectory's)
    samples = 200
    seed = 0
    run_timeout = 300
    margins = true                           # optional: PID's margins on each PID run's plant

    [parameters]                             # plant.NAME: the plant's own parameters
    "plant.m_kg" = { normal = [10.0, 0.5] }
    "plant.F_coulomb_N" = { uniform = [0.6, 1.0] }
    "controller.pid_crossover_frequency" = { values = [20.0, 30.0] }

    [fixed]
    "plant.tau_amp_s" = 2e-4

Names are ``plant.NAME`` (a parameter of the plant's modelDescription.xml),
``controller.NAME`` and ``trajectory.NAME`` (parameters of the controller's and the
trajectory's archives); types and ranges are those of the descriptions. The plant and its
mapping are checked by the native master's own checks, with the command's messages, before
anything runs; the plant's binary is not loaded then.

A run is ``wafer-fmu simulate --fmus FMUS --plant PLANT --map ... --plant-set NAME=VALUE
--set controller.NAME=VALUE ...``: its row holds that command's numbers (``rms_error`` and
``peak_error``, the measured error; ``rms_true_error`` and ``peak_true_error``, the true
position's; ``current_rms``), bit for bit, and the experiment's other metrics of the scan
(``ma``, ``msd``, ``settling_time``, ``current_peak``, ``saturation_duty``; docs/model.md §7).
With ``margins = true`` each PID run also gets PID's margins on that run's plant, as
``wafer-fmu analyze --plant`` computes them at standstill (the plant's response linearised by
its directional derivatives or measured through the FMU, as analyze decides):
``pid_phase_margin_deg``, ``pid_crossover_hz``, ``pid_gain_margin_db``, ``pid_ms`` and
``margins_from`` (linearised or measured); a spread of the plant that eats the margin shows
there.
Each worker's FMU child process opens the three archives once (:class:`wafer_fmu.Loop`) and
runs every scan of the study on them; a plant that crashes or hangs costs that run only (the
child is restarted, the run recorded as failed with the exit status or the FMU's message).
"""

from __future__ import annotations

import atexit
import math
import os
import pickle
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

from .spec import (CONTROLLERS, DERIVED, SpecError, Study, Var, _check_range, _int_key, _unknown, dimensions_of,
                   heatmap_of, model_vars)

TOP_KEYS = ("plant", "map", "plant_interface", "plant_rtol", "plant_atol", "fmus", "controllers", "stop_time",
            "samples", "seed", "parameters", "fixed", "plot", "description", "run_timeout", "margins")
#: The result columns of a loop study's sweep.csv, and the keys of Loop.metrics they come from.
METRICS = {
    "rms_error": "rms_error", "peak_error": "peak_error", "rms_true_error": "rms_true_error",
    "peak_true_error": "peak_true_error", "ma": "ma", "msd": "msd", "settling_time": "settling_time",
    "current_rms": "rms_current", "current_peak": "peak_current", "saturation_duty": "saturation_duty",
}
#: With ``margins = true``: PID's margins on the run's plant (Loop.margins), for the PID runs.
MARGINS = {"pid_phase_margin_deg": "phase_margin_deg", "pid_crossover_hz": "crossover_hz",
           "pid_gain_margin_db": "gain_margin_db", "pid_ms": "ms"}
MODELS = {"controller": "WaferStageController", "trajectory": "ScanTrajectory"}
ALGORITHM = "controller.algorithm"
#: The folder names of the archives a worker gets.
PLANT_FILE = "plant.fmu"


@dataclass
class LoopStudy(Study):
    """A study of the loop with a plant of one's own (``fmu`` is the plant's archive)."""

    map: list = field(default_factory=list)  # ROLE=NAME*FACTOR, as --map
    interface: str = "cs"  # the interface the plant runs as: cs or me
    rtol: float | None = None
    atol: float | None = None
    controller_fmu: Path | None = None
    trajectory_fmu: Path | None = None
    margins: bool = False  # PID's margins on each PID run's plant

    kind: ClassVar[str] = "loop"
    seed_column: ClassVar[bool] = False

    @property
    def metric_columns(self) -> tuple:
        return tuple(METRICS) + (tuple(MARGINS) + ("margins_from",) if self.margins else ())

    def default_seed(self) -> int:
        return 0

    def _start_values(self, params: dict, algorithm, seed: int) -> tuple[dict, dict]:
        values = dict(self.fixed)
        values.update(params)
        values[ALGORITHM] = algorithm
        return values, {}

    def archive_bytes(self) -> bytes:
        """The three archives (plant, controller, trajectory), as one message for the workers."""
        return pickle.dumps({PLANT_FILE: Path(self.fmu).read_bytes(),
                             "WaferStageController.fmu": Path(self.controller_fmu).read_bytes(),
                             "ScanTrajectory.fmu": Path(self.trajectory_fmu).read_bytes()},
                            protocol=4)

    def bed(self) -> dict:
        return {"kind": "loop", "map": list(self.map), "interface": self.interface, "rtol": self.rtol,
                "atol": self.atol, "margins": self.margins}

    def identity_extra(self) -> dict:
        import hashlib

        return {"archives_sha256": hashlib.sha256(self.archive_bytes()).hexdigest(), "loop": self.bed()}

    def what(self) -> str:
        return f"plant {self.fmu} ({self.model_name}, {'Model Exchange' if self.interface == 'me' else 'Co-Simulation'})"


def _package_archives() -> dict[str, Path]:
    try:
        from wafer_fmu import archive
    except ImportError as e:  # the source folder without the built extension
        raise SpecError(f"a study with plant = ... runs in the native master: it needs the installed package "
                        f"wafer_fmu with its extension (pip install .): {e}") from e
    return {m: archive(name) for m, name in MODELS.items()}


def parse_loop_spec(spec: dict, plant: str | Path | None = None, path: Path | None = None) -> LoopStudy:
    """Validates a spec with ``plant = ...`` against the plant's, the controller's and the
    trajectory's descriptions (`plant` overrides the spec's); raises SpecError naming the
    problem and what was expected."""
    from fmpy import read_model_description

    unknown = [k for k in spec if k not in TOP_KEYS]
    if unknown:
        hint = " (the plant's noise is one of its parameters: vary it in [parameters])" \
            if unknown[0] == "noise_seeds" else ""
        hint = hint or (" (a study with plant = ... runs the loop of the three archives; fmu names the testbed)"
                        if unknown[0] == "fmu" else "")
        raise SpecError(f"unknown key {unknown[0]!r}{hint}; valid keys with plant = ...: {', '.join(TOP_KEYS)}")
    if not isinstance(spec["plant"], str):
        raise SpecError(f"plant = {spec['plant']!r}: expected the path of the plant's FMU archive")
    plant_path = Path(plant if plant is not None else spec["plant"])
    if not plant_path.is_file():
        raise SpecError(f"plant = {str(plant_path)!r}: no such file")
    mapping = spec.get("map", [])
    if not (isinstance(mapping, list) and all(isinstance(m, str) for m in mapping)):
        raise SpecError(f"map = {mapping!r}: expected a list of \"ROLE=NAME*FACTOR\" strings, as --map takes them")
    interface = spec.get("plant_interface")
    if interface is not None and not isinstance(interface, str):
        raise SpecError(f"plant_interface = {interface!r}: expected \"cs\" or \"me\"")
    tolerances = {}
    for key in ("plant_rtol", "plant_atol"):
        x = spec.get(key)
        if x is not None and (isinstance(x, bool) or not isinstance(x, (int, float))):
            raise SpecError(f"{key} = {x!r}: expected a number")
        tolerances[key] = None if x is None else float(x)
    try:
        from wafer_fmu import _native
    except ImportError as e:
        raise SpecError(f"a study with plant = ... runs in the native master: it needs the installed package "
                        f"wafer_fmu with its extension (pip install .): {e}") from e
    try:  # the command's own checks and messages; the binary is not loaded
        interface, model = _native.check_plant(str(plant_path), map=mapping, plant_interface=interface,
                                               plant_rtol=tolerances["plant_rtol"], plant_atol=tolerances["plant_atol"])
    except ValueError as e:
        raise SpecError(str(e)) from None
    if interface == "cs" and any(v is not None for v in tolerances.values()):
        raise SpecError("plant_rtol and plant_atol apply to a Model Exchange plant; this plant runs as Co-Simulation "
                        "(plant_interface = \"me\" for an archive that has both)")

    fmus = spec.get("fmus")
    if fmus is None:
        archives = _package_archives()
    else:
        if not isinstance(fmus, str):
            raise SpecError(f"fmus = {fmus!r}: expected the folder of ScanTrajectory.fmu and WaferStageController.fmu")
        archives = {m: Path(fmus) / f"{name}.fmu" for m, name in MODELS.items()}
        for m, p in archives.items():
            if not p.is_file():
                raise SpecError(f"fmus = {fmus!r}: no {p.name} there (wafer-fmu export --out {fmus} writes it)")
    md = {"plant": read_model_description(str(plant_path))}
    for m, p in archives.items():
        md[m] = read_model_description(str(p))
    variables = {}
    for prefix in ("trajectory", "controller", "plant"):
        variables.update(model_vars(md[prefix], prefix))
    valid = [n for n in variables if n != ALGORITHM]
    names = {f"{prefix}.{v.name}" for prefix, d in md.items() for v in d.modelVariables}

    # controllers
    ctrls = spec.get("controllers", ["PID", "SMC", "FOSTA", "ANN-FSA"])
    if not isinstance(ctrls, list) or not ctrls:
        raise SpecError(f"controllers = {ctrls!r}: expected a non-empty list of PID, SMC, FOSTA, ANN-FSA")
    controllers = []
    for c in ctrls:
        key = c.upper() if isinstance(c, str) else c
        if key not in CONTROLLERS:
            raise SpecError(f"controllers: unknown controller {c!r}; valid: PID, SMC, FOSTA, ANN-FSA (or ANN_FSA)")
        item, display = CONTROLLERS[key]
        if display in [d for d, _ in controllers]:
            raise SpecError(f"controllers: {c!r} is listed twice")
        controllers.append((display, item))

    def check_name(section: str, name: str) -> Var:
        if name == ALGORITHM:
            raise SpecError(f"{section}: {name} is chosen by `controllers`, not set as a parameter")
        if name in DERIVED:
            raise SpecError(f"{section}: {name} is defined on the project's plant (its mass and nominal model); "
                            f"with plant = ..., vary the plant's own parameters (plant.NAME)")
        if name not in variables:
            prefix = name.partition(".")[0]
            if prefix not in md:
                raise SpecError(f"{section}: {name!r}: expected plant.NAME, controller.NAME or trajectory.NAME; "
                                f"valid parameters: {', '.join(valid)}")
            if name in names:
                raise SpecError(f"{section}: {name!r} is not a parameter of {md[prefix].modelName} (an input, output "
                                f"or local variable); valid parameters: {', '.join(valid)}")
            raise _unknown(section, name, valid)
        return variables[name]

    grid, random, fixed = dimensions_of(spec, set(variables), check_name)
    for d in grid:
        for x in d.values:
            _check_range("[parameters]", d.name, x, variables[d.name])
    for d in random:
        if d.kind == "uniform":
            for x in d.args:
                _check_range("[parameters]", d.name, x, variables[d.name])
    for name, x in fixed.items():
        _check_range("[fixed]", name, x, variables[name])

    samples = _int_key(spec, "samples", 1, 1)
    seed = _int_key(spec, "seed", 0, 0)
    if samples > 1 and not random:
        raise SpecError(f"samples = {samples}, but nothing is random: add a uniform or normal parameter")
    stop = spec.get("stop_time", "duration")
    if stop != "duration" and not (isinstance(stop, (int, float)) and not isinstance(stop, bool)
                                   and math.isfinite(stop) and stop > 0):
        raise SpecError(f"stop_time = {stop!r}: expected a number > 0 [s] or \"duration\" (the trajectory's)")
    stop = stop if stop == "duration" else float(stop)

    heatmap = heatmap_of(spec, [d.name for d in grid + random])
    description = spec.get("description", "")
    if not isinstance(description, str):
        raise SpecError(f"description = {description!r}: expected a string")
    margins = spec.get("margins", False)
    if not isinstance(margins, bool):
        raise SpecError(f"margins = {margins!r}: expected true (PID's margins on each PID run's plant) or false")
    if margins and not any(item == "PID" for _, item in controllers):
        raise SpecError("margins = true: the margins are PID's; add \"PID\" to controllers")
    run_timeout = spec.get("run_timeout", 300.0)
    if isinstance(run_timeout, bool) or not (isinstance(run_timeout, (int, float)) and math.isfinite(run_timeout)
                                             and run_timeout > 0):
        raise SpecError(f"run_timeout = {run_timeout!r}: expected a number of seconds > 0 (the time limit of one run)")
    return LoopStudy(
        path=path, fmu=plant_path, model_name=model, controllers=controllers, grid=grid, random=random, fixed=fixed,
        noise_seeds=None, samples=samples, seed=seed, stop_time=stop, heatmap=heatmap, vars=variables,
        description=description, outputs=tuple(METRICS), run_timeout=float(run_timeout), map=list(mapping),
        interface=interface, rtol=tolerances["plant_rtol"], atol=tolerances["plant_atol"],
        controller_fmu=archives["controller"], trajectory_fmu=archives["trajectory"], margins=margins)


# --------------------------------------------------------------------------------------
# The workers' side
# --------------------------------------------------------------------------------------

# digest -> the folder holding the three archives in this process
_FOLDERS: dict[str, str] = {}


def is_prepared(digest: str) -> bool:
    return digest in _FOLDERS


def prepare(data, digest: str) -> str:
    """The folder of the three archives of a loop study in this process: written once from
    `data` (LoopStudy.archive_bytes), or already there (`data` None); a folder path is taken
    as it is."""
    hit = _FOLDERS.get(digest)
    if hit is not None:
        return hit
    if data is None:
        raise RuntimeError(f"the archives {digest[:16]} are not installed in this process (the InstallFMU worker "
                           f"plugin is missing)")
    if isinstance(data, (str, os.PathLike)) and Path(data).is_dir():
        _FOLDERS[digest] = str(data)
        return str(data)
    files = pickle.loads(bytes(data))
    root = tempfile.mkdtemp(prefix=f"wafer-sweep-loop-{os.getpid()}-")
    atexit.register(shutil.rmtree, root, ignore_errors=True)
    for name, content in files.items():
        Path(root, name).write_bytes(content)
    _FOLDERS[digest] = root
    return root


def empty_result(index: int) -> dict:
    out = {"index": index, "status": "failed", "message": "", "stop_time": None, "margins_from": None}
    out.update({m: None for m in (*METRICS, *MARGINS)})
    return out


class LoopBed:
    """The scans of one process on one :class:`wafer_fmu.Loop` (the archives in `folder`
    opened once); ``run`` has the signature of :meth:`wafer_sweep.testbed.Testbed.run`."""

    def __init__(self, folder: str, bed: dict):
        from wafer_fmu import Loop

        mapping = dict(entry.split("=", 1) for entry in bed["map"])
        self.loop = Loop(plant=Path(folder) / PLANT_FILE, map=mapping or None,
                         controller=Path(folder) / "WaferStageController.fmu",
                         trajectory=Path(folder) / "ScanTrajectory.fmu", plant_interface=bed["interface"],
                         plant_rtol=bed["rtol"], plant_atol=bed["atol"])
        self.margins = bool(bed.get("margins"))
        self.fmu_s = 0.0  # time spent in the runs, summed
        self.fmu_cpu_s = 0.0

    def run(self, index: int, start_values: dict, stop_time) -> dict:
        """One scan; never raises: a problem becomes status "failed" with its message."""
        from wafer_fmu import WaferFmuError

        out = empty_result(index)
        t0, c0 = time.perf_counter(), time.process_time()
        try:
            m = self.loop.metrics(start_values, stop=None if stop_time == "duration" else float(stop_time))
            for column, key in METRICS.items():
                out[column] = float(m[key])
            out["stop_time"] = float(m["stop_time"])
            finite = [c for c in METRICS if c != "settling_time"]  # "never settles" is inf
            if all(math.isfinite(out[c]) for c in finite):
                out["status"] = "ok"
            else:
                out["message"] = "a metric is not finite"
        except (WaferFmuError, ValueError) as e:
            out["message"] = str(e)
        if self.margins and start_values.get(ALGORITHM) == "PID":
            try:
                m = self.loop.margins(start_values)
                for column, key in MARGINS.items():
                    out[column] = None if m[key] is None else float(m[key])
                out["margins_from"] = m["response"]
            except (WaferFmuError, ValueError) as e:
                out["message"] = "; ".join(x for x in (out["message"], f"margins: {e}") if x)
        self.fmu_s += time.perf_counter() - t0
        self.fmu_cpu_s += time.process_time() - c0
        return out
