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

fmucontainer 2.0 instantiates an FMU that has Event Mode with it, but drives no input clock
and exchanges clocked variables only when their clock ticks: the FMI 3.0 controller with its
clock ``sample`` would never get its inputs. The FMI 3.0 container is therefore built from
``export --fmi-version 3 --no-clocks`` (the controller described without its clock), and the
test checks that the clocked archive starves in it, the reason for the option.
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


def unclocked3(wafer_bin, out) -> dict[str, object]:
    """The FMI 3.0 archives of ``export --fmi-version 3 --no-clocks``."""
    subprocess.run([str(wafer_bin), "export", "--fmi-version", "3", "--no-clocks", "--out", str(out)],
                   check=True, capture_output=True, text=True)
    return {name.removesuffix(".fmu"): out / name for name in CONTAINER["fmu"]}


@pytest.fixture(scope="module")
def containers(fmus, wafer_bin, tmp_path_factory):
    root = tmp_path_factory.mktemp("containers")
    return {
        "FMI 2.0": build_container(fmus, root / "fmi2", "2"),
        "FMI 3.0": build_container(unclocked3(wafer_bin, root / "export3"), root / "fmi3", "3"),
    }


def test_no_clocks_describes_the_controller_without_its_clock(wafer_bin, fmus3, tmp_path):
    plain = read_model_description(str(unclocked3(wafer_bin, tmp_path)["WaferStageController"]))
    clocked = read_model_description(str(fmus3["WaferStageController"]))
    assert clocked.coSimulation.hasEventMode and clocked.scheduledExecution is not None
    assert not plain.coSimulation.hasEventMode and plain.scheduledExecution is None
    assert plain.guid == clocked.guid
    assert [v.name for v in plain.modelVariables if v.type == "Clock"] == []
    assert all(not v.clocks for v in plain.modelVariables)
    by_name = {v.name: v for v in plain.modelVariables}
    assert by_name["position_measured"].variability == "continuous"
    assert all(not u.dependencies for u in plain.outputs)


def test_the_clocked_controller_gets_no_inputs_in_the_container(fmus3, tmp_path):
    """What --no-clocks is for: with the clock the container never ticks it, so the controller
    sees its start inputs (0) and commands nothing while the reference moves."""
    archive = build_container(fmus3, tmp_path / "clocked", "3")
    r = simulate_fmu(str(archive), stop_time=1.0, output_interval=1e-3)
    assert np.max(np.abs(r["reference"])) > 1e-5
    assert np.max(np.abs(r["current"])) == 0.0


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
