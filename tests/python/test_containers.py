"""The default archives in a master that stops at any status but OK.

fmu-manipulation-toolbox's ``fmucontainer`` packs FMUs into one container FMU whose runtime
turns any status other than OK from an embedded FMU into an error. A container of the three
loop FMUs (trajectory, controller, plant), built once from the FMI 2.0 archives and once from
the FMI 3.0 archives, runs in fmpy with the default start values for every algorithm (the
controller's ``algorithm`` Enumeration becomes the container's Integer parameter, Int64 in
the FMI 3.0 container), and its traces equal the native master's bit for bit. The default
ANN_FSA with the paper's gains (outside Theorem 1) is the case that such masters refused
while fmi2ExitInitializationMode returned fmi2Warning.

The container's runtime exchanges every output at each 1 ms point before any FMU steps
(Jacobi), as the native master does.
"""

from __future__ import annotations

import json
import shutil
import subprocess

import numpy as np
import pytest
from conftest import ALGORITHMS, tool
from fmpy import read_model_description, simulate_fmu

STOP = 0.5
ALGORITHM_VALUES = {"PID": 1, "SMC": 2, "FOSTA": 3, "ANN_FSA": 4}

CONTAINER = {
    "name": "Loop.fmu",
    "step_size": 0.001,
    "auto_parameter": True,
    "fmu": ["ScanTrajectory.fmu", "WaferStageController.fmu", "WaferStagePlant.fmu"],
    "link": [
        ["ScanTrajectory.fmu", "position", "WaferStageController.fmu", "reference_position"],
        ["ScanTrajectory.fmu", "velocity", "WaferStageController.fmu", "reference_velocity"],
        ["ScanTrajectory.fmu", "acceleration", "WaferStageController.fmu", "reference_acceleration"],
        ["WaferStagePlant.fmu", "position_measured", "WaferStageController.fmu", "position_measured"],
        ["WaferStageController.fmu", "current", "WaferStagePlant.fmu", "current"],
    ],
    "output": [
        ["ScanTrajectory.fmu", "position", "reference"],
        ["WaferStagePlant.fmu", "position_measured", "measured"],
        ["WaferStagePlant.fmu", "position", "position"],
        ["WaferStageController.fmu", "current", "current"],
    ],
}

# The container's output -> the native master's CSV column.
SIGNALS = {"reference": "reference", "measured": "measured", "position": "position", "current": "current"}


def build_container(sources: dict[str, object], folder, fmi: str):
    folder.mkdir(parents=True)
    for name in CONTAINER["fmu"]:
        shutil.copy(sources[name.removesuffix(".fmu")], folder / name)
    (folder / "loop.json").write_text(json.dumps(CONTAINER, indent=1))
    cmd = [tool("fmucontainer"), "-container", "loop.json", "-fmu-directory", str(folder), "-fmi", fmi]
    p = subprocess.run(cmd, capture_output=True, text=True, cwd=folder, timeout=300)
    archive = folder / "Loop.fmu"
    assert p.returncode == 0 and archive.is_file(), f"{' '.join(cmd)} failed:\n{p.stdout}\n{p.stderr}"
    return archive


@pytest.fixture(scope="module")
def containers(fmus, fmus3, tmp_path_factory):
    root = tmp_path_factory.mktemp("containers")
    return {
        "FMI 2.0": build_container(fmus, root / "fmi2", "2"),
        "FMI 3.0": build_container(fmus3, root / "fmi3", "3"),
    }


@pytest.mark.parametrize("version", ["FMI 2.0", "FMI 3.0"])
def test_the_algorithm_is_the_containers_integer_parameter(containers, version):
    md = read_model_description(str(containers[version]))
    (v,) = [v for v in md.modelVariables if v.name == "waferstagecontroller.algorithm"]
    assert v.type == {"FMI 2.0": "Integer", "FMI 3.0": "Int64"}[version]
    assert int(v.start) == ALGORITHM_VALUES["ANN_FSA"], "the controller's start value, ANN_FSA"


@pytest.mark.parametrize("version", ["FMI 2.0", "FMI 3.0"])
@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_the_container_runs_the_default_archives_equal_to_the_native_master(
    containers, run_native, version, algorithm
):
    start = {}
    if algorithm != "ANN_FSA":  # ANN_FSA runs with no start value set at all
        start["waferstagecontroller.algorithm"] = ALGORITHM_VALUES[algorithm]
    r = simulate_fmu(
        str(containers[version]),
        stop_time=STOP,
        output_interval=1e-3,
        start_values=start,
        output=list(SIGNALS),
    )
    native = run_native({"controller": {"algorithm": algorithm}}, stop=STOP)
    assert len(r) == len(native["time"]) == round(STOP / 1e-3) + 1
    np.testing.assert_array_equal(r["time"], native["time"])
    for ours, theirs in SIGNALS.items():
        diff = np.flatnonzero(r[ours] != native[theirs])
        assert diff.size == 0, (
            f"{version} container, {algorithm}: {ours} differs from the native master at "
            f"t = {r['time'][diff[0]]} s: {r[ours][diff[0]]!r} != {native[theirs][diff[0]]!r}"
        )
    assert np.ptp(native["current"]) > 0, "the loop moved"


def test_the_testbed_with_its_default_start_values_runs_in_a_container(archives, tmp_path):
    """The testbed alone in a container: its ANN_FSA with the paper's gains initializes with OK."""
    folder = tmp_path / "testbed"
    folder.mkdir()
    shutil.copy(archives["WaferStageTestbed"], folder / "WaferStageTestbed.fmu")
    spec = {
        "name": "Bed.fmu",
        "step_size": 0.001,
        "fmu": ["WaferStageTestbed.fmu"],
        "output": [["WaferStageTestbed.fmu", "rms_error", "rms_error"]],
    }
    (folder / "bed.json").write_text(json.dumps(spec))
    cmd = [tool("fmucontainer"), "-container", "bed.json", "-fmu-directory", str(folder)]
    p = subprocess.run(cmd, capture_output=True, text=True, cwd=folder, timeout=300)
    assert p.returncode == 0, f"{p.stdout}\n{p.stderr}"
    r = simulate_fmu(str(folder / "Bed.fmu"), stop_time=STOP, output_interval=1e-3, output=["rms_error"])
    assert r["time"][-1] == pytest.approx(STOP)
    assert 1e-7 < r["rms_error"][-1] < 1e-4, r["rms_error"][-1]
