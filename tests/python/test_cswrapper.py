"""A foreign plant that is Model Exchange only, used through fmpy's Co-Simulation wrapper
(``fmpy.cswrapper``, in fmpy 0.3.27 and older; installed beside the test environment by
``tests/run.sh``, found through ``WAFER_FMU_CSWRAPPER``).

The ME-only plant is the project's own FMI 2.0 plant with its ``<CoSimulation>`` element
removed: ``wafer-fmu simulate --plant`` refuses it and names the wrapper; wrapped with the
command the README gives, it runs alone in fmpy and in the closed loop of ``wafer-fmu
simulate --plant``, and follows the co-simulation plant.

The wrapper integrates with CVode at its fixed tolerances (relative and absolute 1e-4),
so it follows the plant's own integrator to that accuracy only: measured 3.0e-4 m of
position (0.34 m of travel) and 7.0e-4 m/s of velocity over one second at 0.5 A; held to
1e-3 m and 2e-3 m/s. The closed loop's RMS error (PID, 0.5 s) is held to 5 % of the native
plant's (measured: 1.548e-5 m against 1.544e-5 m, 0.3 %).
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
from conftest import REPO, load_csv, rms

START = {"sensor_noise": 0.0, "sensor_resolution": 0.0}
IDENTITY = ["current=current*1", "position_measured=position_measured", "position=position"]


def cswrapper_dir() -> Path:
    d = Path(os.environ.get("WAFER_FMU_CSWRAPPER", REPO / ".venv" / "fmpy-cswrapper"))
    assert (d / "fmpy" / "cswrapper" / "__init__.py").is_file(), (
        f"fmpy's cswrapper is not installed in {d}: pip install --no-deps --target {d} "
        "-r tests/python/requirements-cswrapper.txt (tests/run.sh does)"
    )
    return d


def model_exchange_only(src: Path, out: Path) -> Path:
    """A copy of the archive whose description declares Model Exchange only."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                text, n = re.subn(r"\s*<CoSimulation\b[^>]*/>", "", data.decode())
                assert n == 1
                data = text.encode()
            zout.writestr(item, data)
    return out


@pytest.fixture(scope="module")
def plants(fmus, tmp_path_factory):
    d = tmp_path_factory.mktemp("cswrapper")
    me_only = model_exchange_only(fmus["WaferStagePlant"], d / "PlantME.fmu")
    wrapped = d / "PlantWrapped.fmu"
    wrapped.write_bytes(me_only.read_bytes())
    # The README's command: fmpy's add-cswrapper, in place.
    env = {**os.environ, "PYTHONPATH": str(cswrapper_dir())}
    p = subprocess.run([sys.executable, "-m", "fmpy.cli", "add-cswrapper", str(wrapped)],
                       env=env, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stdout + p.stderr
    return me_only, wrapped


def test_the_model_exchange_only_plant_is_refused_with_the_wrapper_named(wafer_bin, fmus, plants, tmp_path):
    me_only, _ = plants
    assert fmpy.read_model_description(str(me_only)).coSimulation is None
    cmd = [str(wafer_bin), "simulate", "--fmus", str(fmus["WaferStageController"].parent),
           "--plant", str(me_only), *[a for m in IDENTITY for a in ("--map", m)], "--stop", "0.1"]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert p.returncode != 0
    assert "is Model Exchange only; expected FMI 2.0 Co-Simulation" in p.stderr, p.stderr
    assert "add-cswrapper" in p.stderr, p.stderr


def test_the_wrapped_plant_follows_the_co_simulation_plant(fmus, plants):
    _, wrapped = plants
    md = fmpy.read_model_description(str(wrapped))
    assert md.coSimulation is not None and md.coSimulation.modelIdentifier != "WaferStagePlant"
    assert "Co-Simulation wrapper" in md.generationTool
    inputs = np.array([(0.0, 0.5, 0.0), (1.0, 0.5, 0.0)],
                      dtype=[("time", float), ("current", float), ("external_force", float)])
    common = dict(start_time=0.0, stop_time=1.0, output_interval=1e-3, step_size=1e-3, start_values=START,
                  input=inputs, output=["position", "velocity"])
    cs = fmpy.simulate_fmu(str(fmus["WaferStagePlant"]), fmi_type="CoSimulation", **common)
    w = fmpy.simulate_fmu(str(wrapped), fmi_type="CoSimulation", **common)
    assert len(w) == len(cs) and np.array_equal(w["time"], cs["time"])
    assert np.max(np.abs(cs["position"])) > 0.1  # the stage moves
    dp = np.max(np.abs(w["position"] - cs["position"]))
    dv = np.max(np.abs(w["velocity"] - cs["velocity"]))
    print(f"wrapped ME plant against the CS plant: position {dp:.2e} m, velocity {dv:.2e} m/s")
    assert dp < 1e-3 and dv < 2e-3


def test_the_wrapped_plant_runs_in_the_closed_loop(wafer_bin, fmus, plants, tmp_path):
    _, wrapped = plants
    base = [str(wafer_bin), "simulate", "--fmus", str(fmus["WaferStageController"].parent),
            "--set", "controller.algorithm=PID", "--stop", "0.5"]
    runs = {}
    for name, extra in [("native", []),
                        ("wrapped", ["--plant", str(wrapped), *[a for m in IDENTITY for a in ("--map", m)]])]:
        csv = tmp_path / f"{name}.csv"
        p = subprocess.run([*base, *extra, "--csv", str(csv)], capture_output=True, text=True, timeout=300)
        assert p.returncode == 0, p.stdout + p.stderr
        runs[name] = load_csv(csv)
    native, wrapped_run = rms(runs["native"]["error"]), rms(runs["wrapped"]["error"])
    print(f"closed-loop RMS error: native plant {native:.3e} m, wrapped ME plant {wrapped_run:.3e} m")
    assert 0 < native and abs(wrapped_run - native) < 0.05 * native
