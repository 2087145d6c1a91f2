"""Shared fixtures of the Python test suite.

* where the archives and the `wafer-fmu` binary are (``WAFER_FMU_DIST``, ``WAFER_FMU_BIN``;
  fallback ``target/test-fmus`` and ``target/release/wafer-fmu`` under the repository root),
* ``run_native``: runs the native master (``wafer-fmu simulate``) and loads its CSV,
* ``jacobi_loop``: a hand-written fmpy ``FMU2Slave`` master that follows exactly the native
  master's scheme (crates/wafer-fmu-tools/src/master/mod.rs) and returns the same columns; ``jacobi_loop3``: the same
  master on the FMI 3.0 archives with ``FMU3Slave`` (``WAFER_FMU_DIST3``; fallback the
  ``fmi3`` folder of the FMI 2.0 archives' folder).

Nothing here skips: a missing archive, binary or tool is a test failure. A test that needs
a tool only ``.ci/run`` installs calls :func:`missing`: a failure under CI (:func:`in_ci`),
a skip with its reason elsewhere.
"""

from __future__ import annotations

import atexit
import os
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave

REPO = Path(__file__).resolve().parents[2]
VENV_BIN = Path(sys.executable).parent


def in_ci() -> bool:
    """Whether this is CI's run: ``CI`` is ``true`` (``.ci/run`` sets it) or ``1``, as for
    ``tests/run.sh`` and the Rust tests (``tests/memcheck``)."""
    return os.environ.get("CI", "").strip().lower() in ("true", "1")


def missing(reason: str) -> None:
    """A tool or permission that ``.ci/run`` provides is missing: a failure under CI, a skip
    with its reason elsewhere."""
    if in_ci():
        pytest.fail(f"{reason}; .ci/run provides it, so under CI this is a failure")
    pytest.skip(reason)

MODELS = ("ScanTrajectory", "WaferStagePlant", "WaferStageController")
# Every archive of the export: the three loop FMUs and the testbed that composes them.
ARCHIVES = MODELS + ("WaferStageTestbed",)
ALGORITHMS = ("PID", "SMC", "FOSTA", "ANN_FSA")
COLUMNS = ("time", "reference", "measured", "position", "error", "true_error", "current")

# The plant's "linear" configuration: M p'' = Ke sat(i) - Kv p' (saturation far away).
LINEAR_PLANT = {
    "coulomb_friction": 0.0,
    "cogging_force": 0.0,
    "ripple_factor": 0.0,
    "cable_force": 0.0,
    "cable_stiffness": 0.0,
    "sensor_noise": 0.0,
    "sensor_resolution": 0.0,
    "current_limit": 1e4,
}


def dist_dir() -> Path:
    return Path(os.environ.get("WAFER_FMU_DIST", REPO / "target" / "test-fmus"))


def dist3_dir() -> Path:
    return Path(os.environ.get("WAFER_FMU_DIST3", dist_dir() / "fmi3"))


def bin_path() -> Path:
    return Path(os.environ.get("WAFER_FMU_BIN", REPO / "target" / "release" / "wafer-fmu"))


def tool(name: str) -> str:
    """A console script of the virtualenv (or on PATH); fails when missing."""
    cand = VENV_BIN / name
    if cand.exists():
        return str(cand)
    found = shutil.which(name)
    assert found, f"tool {name!r} not found beside {sys.executable} nor on PATH"
    return found


@pytest.fixture(scope="session")
def fmus() -> dict[str, Path]:
    """Model identifier -> archive path; fails when an archive is missing."""
    d = dist_dir()
    paths = {m: d / f"{m}.fmu" for m in MODELS}
    missing = [str(p) for p in paths.values() if not p.is_file()]
    assert not missing, f"missing archives (set WAFER_FMU_DIST or run the export): {missing}"
    return paths


@pytest.fixture(scope="session")
def fmus3() -> dict[str, Path]:
    """Model identifier -> FMI 3.0 archive path (the testbed too); fails when one is missing."""
    d = dist3_dir()
    paths = {m: d / f"{m}.fmu" for m in MODELS + ("WaferStageTestbed",)}
    missing = [str(p) for p in paths.values() if not p.is_file()]
    assert not missing, f"missing FMI 3.0 archives (set WAFER_FMU_DIST3 or export --fmi-version 3): {missing}"
    return paths


@pytest.fixture(scope="session")
def archives() -> dict[str, Path]:
    """Model identifier -> archive path for every archive (ARCHIVES); fails when one is missing."""
    d = dist_dir()
    paths = {m: d / f"{m}.fmu" for m in ARCHIVES}
    missing = [str(p) for p in paths.values() if not p.is_file()]
    assert not missing, f"missing archives (set WAFER_FMU_DIST or run the export): {missing}"
    return paths


@pytest.fixture(scope="session")
def wafer_bin() -> Path:
    b = bin_path()
    assert b.is_file() and os.access(b, os.X_OK), f"wafer-fmu binary not found at {b} (set WAFER_FMU_BIN)"
    return b


# --------------------------------------------------------------------------------------
# Native master
# --------------------------------------------------------------------------------------


def load_csv(path: Path) -> dict[str, np.ndarray]:
    with open(path) as f:
        header = f.readline().strip().split(",")
    assert tuple(header) == COLUMNS, f"unexpected CSV header {header}"
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {name: data[:, i] for i, name in enumerate(header)}


def settings_args(settings: dict[str, dict[str, object]]) -> list[str]:
    args = []
    for model, values in settings.items():
        for name, value in values.items():
            args += ["--set", f"{model}.{name}={value}"]
    return args


@pytest.fixture
def run_native(wafer_bin, fmus, tmp_path):
    """run_native(settings, step=None, stop=None) -> columns of the native master's CSV.

    ``settings`` is {"controller"|"plant"|"trajectory": {name: value}}; fails (with the
    master's stderr) when the master exits non-zero.
    """
    counter = iter(range(1_000_000))

    def run(settings, step=None, stop=None):
        out = tmp_path / f"native_{next(counter)}.csv"
        cmd = [str(wafer_bin), "simulate", "--fmus", str(fmus["WaferStagePlant"].parent)]
        cmd += settings_args(settings)
        if step is not None:
            cmd += ["--step", repr(float(step))]
        if stop is not None:
            cmd += ["--stop", repr(float(stop))]
        cmd += ["--csv", str(out)]
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        assert p.returncode == 0, f"{' '.join(cmd)} failed ({p.returncode}):\n{p.stdout}\n{p.stderr}"
        return load_csv(out)

    return run


# --------------------------------------------------------------------------------------
# fmpy FMU2Slave Jacobi master
# --------------------------------------------------------------------------------------

_EXTRACTED: dict[Path, tuple[str, object]] = {}
_UNZIP_ROOT = Path(tempfile.mkdtemp(prefix="wafer-fmu-tests-"))
atexit.register(shutil.rmtree, _UNZIP_ROOT, ignore_errors=True)


def extracted(path: Path):
    """(unzip directory, model description) of an archive, extracted once per session."""
    path = Path(path).resolve()
    if path not in _EXTRACTED:
        unzipdir = _UNZIP_ROOT / f"{len(_EXTRACTED)}_{path.stem}"
        _EXTRACTED[path] = (extract(str(path), unzipdir=str(unzipdir)), read_model_description(str(path)))
    return _EXTRACTED[path]


@dataclass
class Slave:
    """An instantiated FMU2Slave with name-based access."""

    fmu: FMU2Slave
    md: object
    vrs: dict = field(default_factory=dict)
    running: bool = False

    @classmethod
    def open(cls, path: Path, instance_name: str) -> "Slave":
        unzipdir, md = extracted(path)
        fmu = FMU2Slave(
            guid=md.guid,
            unzipDirectory=unzipdir,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=instance_name,
        )
        fmu.instantiate()
        return cls(fmu, md, {v.name: v for v in md.modelVariables})

    def vr(self, name: str) -> int:
        assert name in self.vrs, f"{self.md.modelName} has no variable {name!r}"
        return self.vrs[name].valueReference

    def set(self, name: str, value) -> None:
        """Sets a Real, Integer, Enumeration (value or item name) or Boolean variable."""
        v = self.vrs[name] if name in self.vrs else None
        assert v is not None, f"{self.md.modelName} has no variable {name!r}"
        if v.type == "Real":
            self.fmu.setReal([v.valueReference], [float(value)])
        elif v.type == "Enumeration":
            if isinstance(value, str):
                items = {i.name: int(i.value) for i in v.declaredType.items}
                assert value in items, f"{name}: {value!r} is none of {sorted(items)}"
                value = items[value]
            self.fmu.setInteger([v.valueReference], [int(value)])
        elif v.type == "Integer":
            self.fmu.setInteger([v.valueReference], [int(value)])
        elif v.type == "Boolean":
            if isinstance(value, str):
                value = value == "true"
            self.fmu.setBoolean([v.valueReference], [bool(value)])
        else:
            raise AssertionError(f"{name}: type {v.type} not handled")

    def set_all(self, values: dict) -> None:
        for k, val in values.items():
            self.set(k, val)

    def get(self, name: str) -> float:
        return self.fmu.getReal([self.vr(name)])[0]

    def initialize(self, stop_time: float) -> None:
        self.fmu.setupExperiment(startTime=0.0, stopTime=stop_time)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        self.running = True

    # The typed calls the Jacobi loop makes (FMI 2.0 names; Slave3 has the FMI 3.0 ones).
    def read(self, vrs) -> list:
        return self.fmu.getReal(vrs)

    def write(self, vrs, values) -> None:
        self.fmu.setReal(vrs, values)

    def step(self, t: float, h: float) -> None:
        self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)

    def probe_initialization(self) -> None:
        """Into initialization mode from t = 0, to read calculated parameters."""
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()

    def close(self) -> None:
        """terminate (when initialized; an instance in the error state may refuse) and free."""
        try:
            if self.running:
                self.fmu.terminate()
        except Exception:
            pass
        self.fmu.freeInstance()


def jacobi_loop(
    fmus: dict[str, Path],
    controller: dict | None = None,
    plant: dict | None = None,
    trajectory: dict | None = None,
    step: float = 1e-3,
    stop: float | None = None,
    plant_fmu: Path | None = None,
    time_of=None,
    slave=None,
) -> dict[str, np.ndarray]:
    """The closed loop trajectory -> controller <- plant, controller -> plant, exactly as
    the native master (crates/wafer-fmu-tools/src/master/mod.rs) runs it:

    * parameters are set after instantiation, before setupExperiment;
    * the stop time is given or the trajectory's calculated parameter ``duration``, read
      in initialization mode, after which the trajectory is reset and set up again;
    * N = round(stop / h); setupExperiment(0, N h), enter/exitInitializationMode;
    * at every t_n = n h (n an integer) read all outputs, record, set all inputs from the
      outputs at t_n, doStep(t_n, h) the trajectory, the controller and the plant.

    ``plant_fmu`` replaces WaferStagePlant by another archive with the same port names.
    Returns the native CSV's columns. ``time_of(n)`` replaces t_n = n * step, and then each step is
    doStep(t_n, t_{n+1} - t_n): this reproduces a master that represents time differently
    (libcosim: integer nanoseconds, converted to double per call). ``slave`` is the class
    that opens the archives (``Slave``, FMI 2.0, by default; ``Slave3`` for FMI 3.0).
    """
    slave = slave or Slave
    traj = slave.open(fmus["ScanTrajectory"], "trajectory")
    ctrl = slave.open(fmus["WaferStageController"], "controller")
    plnt = slave.open(plant_fmu or fmus["WaferStagePlant"], "plant")
    slaves = (traj, ctrl, plnt)
    try:
        for s, values in ((traj, trajectory), (ctrl, controller), (plnt, plant)):
            s.set_all(values or {})
        if stop is None:
            traj.probe_initialization()
            stop = traj.get("duration")
            traj.fmu.reset()
            traj.set_all(trajectory or {})
        n_steps = int(round(stop / step))
        for s in slaves:
            s.initialize(n_steps * step)

        r_vr = [traj.vr(n) for n in ("position", "velocity", "acceleration")]
        y_vr = [plnt.vr(n) for n in ("position_measured", "position")]
        u_vr = [ctrl.vr("current")]
        ctrl_in = [ctrl.vr(n) for n in ("position_measured", "reference_position", "reference_velocity", "reference_acceleration")]
        plant_in = [plnt.vr("current")]

        rows = np.empty((n_steps + 1, len(COLUMNS)))
        for n in range(n_steps + 1):
            t = n * step if time_of is None else time_of(n)
            r = traj.read(r_vr)
            y = plnt.read(y_vr)
            u = ctrl.read(u_vr)
            rows[n] = (t, r[0], y[0], y[1], y[0] - r[0], y[1] - r[0], u[0])
            if n == n_steps:
                break
            ctrl.write(ctrl_in, [y[0], r[0], r[1], r[2]])
            plnt.write(plant_in, u)
            h = step if time_of is None else time_of(n + 1) - t
            for s in slaves:
                s.step(t, h)
    finally:
        for s in slaves:
            s.close()
    return {name: rows[:, i] for i, name in enumerate(COLUMNS)}


# --------------------------------------------------------------------------------------
# fmpy FMU3Slave Jacobi master
# --------------------------------------------------------------------------------------


@dataclass
class Slave3(Slave):
    """An instantiated FMU3Slave with name-based access (the FMI 3.0 calls; `vr`,
    `set_all` and `close` are Slave's)."""

    @classmethod
    def open(cls, path: Path, instance_name: str) -> "Slave3":
        unzipdir, md = extracted(path)
        assert md.fmiVersion == "3.0", f"{path} is not an FMI 3.0 archive"
        fmu = FMU3Slave(
            guid=md.guid,
            unzipDirectory=unzipdir,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=instance_name,
        )
        fmu.instantiate()
        return cls(fmu, md, {v.name: v for v in md.modelVariables})

    def set(self, name: str, value) -> None:
        """Sets a Float64, Int32, Enumeration (value or item name, through setInt64) or Boolean."""
        v = self.vrs.get(name)
        assert v is not None, f"{self.md.modelName} has no variable {name!r}"
        if v.type == "Float64":
            self.fmu.setFloat64([v.valueReference], [float(value)])
        elif v.type == "Enumeration":
            if isinstance(value, str):
                items = {i.name: int(i.value) for i in v.declaredType.items}
                assert value in items, f"{name}: {value!r} is none of {sorted(items)}"
                value = items[value]
            self.fmu.setInt64([v.valueReference], [int(value)])
        elif v.type == "Int32":
            self.fmu.setInt32([v.valueReference], [int(value)])
        elif v.type == "Boolean":
            if isinstance(value, str):
                value = value == "true"
            self.fmu.setBoolean([v.valueReference], [bool(value)])
        else:
            raise AssertionError(f"{name}: type {v.type} not handled")

    def get(self, name: str) -> float:
        return self.fmu.getFloat64([self.vr(name)])[0]

    def initialize(self, stop_time: float) -> None:
        self.fmu.enterInitializationMode(startTime=0.0, stopTime=stop_time)
        self.fmu.exitInitializationMode()
        self.running = True

    def read(self, vrs) -> list:
        return self.fmu.getFloat64(vrs)

    def write(self, vrs, values) -> None:
        self.fmu.setFloat64(vrs, values)

    def step(self, t: float, h: float) -> None:
        """fmi3DoStep; its event, terminate and early-return flags must stay false."""
        event, terminate, early, last = self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        assert not (event or terminate or early) and last == t + h

    def probe_initialization(self) -> None:
        self.fmu.enterInitializationMode(startTime=0.0)


def jacobi_loop3(
    fmus3: dict[str, Path],
    controller: dict | None = None,
    plant: dict | None = None,
    trajectory: dict | None = None,
    step: float = 1e-3,
    stop: float | None = None,
) -> dict[str, np.ndarray]:
    """``jacobi_loop`` on the FMI 3.0 archives: the same scheme through FMU3Slave
    (enterInitializationMode takes the start and stop time, doStep returns the event and
    early-return flags, which must stay false)."""
    return jacobi_loop(fmus3, controller=controller, plant=plant, trajectory=trajectory, step=step, stop=stop,
                       slave=Slave3)


def rms(x) -> float:
    x = np.asarray(x)
    return float(np.sqrt(np.mean(x * x)))


@pytest.fixture(scope="session")
def loop(fmus):
    """loop(**kwargs): jacobi_loop bound to the archives under test."""

    def run(**kwargs):
        return jacobi_loop(fmus, **kwargs)

    return run
