"""The three FMUs in a real co-simulation engine: libcosim (libcosimpy), against the fmpy
Jacobi master of conftest.py.

libcosim's timing (see libcosim_loop.py): Jacobi like ours, but time is integer
nanoseconds and each call gets t_n = double(n 10^6)/1e9 and h_n = t_{n+1} - t_n. Our masters
compute t_n = n * 0.001 with a constant h = 0.001; the two differ in the last bit at some n
(9 * 0.001 != 0.009). So:

* the fmpy loop driven with libcosim's time points reproduces libcosim bit for bit;
* against the fmpy loop with t_n = n h the traces differ at rounding level only. Measured on
  the full scan with PID and the default (noisy, quantised) plant: reference <= 3.5e-17 m,
  sensor readings identical, true position <= 3.9e-13 m (1e-11 of its range; the stiff
  smoothed Coulomb friction amplifies rounding at standstill), current <= 1.3e-12 A
  (5e-12 of its range), RMS error 1.5e-14 relative. The test demands 1e-9 of each
  signal's range, and 1e-9 relative on the RMS error.
"""

import json
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from conftest import ALGORITHMS, jacobi_loop, rms

HERE = Path(__file__).resolve().parent
STEP_NS = 1_000_000
SEED = 3


@pytest.fixture(scope="module")
def library(fmus, tmp_path_factory):
    """The shared library inside the archives under test."""
    d = tmp_path_factory.mktemp("lib")
    with zipfile.ZipFile(fmus["WaferStageController"]) as z:
        z.extract("binaries/linux64/WaferStageController.so", d)
    return d / "binaries/linux64/WaferStageController.so"


def controller_with_default(algorithm, wafer_bin, library, tmp_path):
    """A controller archive whose `algorithm` start value is `algorithm` (libcosim cannot set
    Enumeration variables), exported by `wafer-fmu export --config` from the same library."""
    cfg = tmp_path / f"{algorithm}.toml"
    cfg.write_text(f'[controller]\nalgorithm = "{algorithm}"\n')
    out = tmp_path / f"export_{algorithm}"
    cmd = [str(wafer_bin), "export", "--config", str(cfg), "--out", str(out), "--library", str(library)]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, f"{' '.join(cmd)}: {p.stdout}{p.stderr}"
    return out / "WaferStageController.fmu"


def run_libcosim(fmus, controller_fmu, stop_ns, tmp_path, plant_int=None, plant_real=None):
    out = tmp_path / "libcosim.npz"
    cfg = {
        "trajectory": str(fmus["ScanTrajectory"]),
        "controller": str(controller_fmu),
        "plant": str(fmus["WaferStagePlant"]),
        "step_ns": STEP_NS,
        "stop_ns": stop_ns,
        "integer": {"plant": plant_int or {}},
        "real": {"plant": plant_real or {}},
        "out": str(out),
    }
    p = subprocess.run(
        [sys.executable, str(HERE / "libcosim_loop.py"), json.dumps(cfg)],
        capture_output=True, text=True, timeout=120,
    )
    tail = "\n".join((p.stdout + p.stderr).splitlines()[-30:])
    assert p.returncode == 0, f"libcosim run failed ({p.returncode}):\n{tail}"
    with np.load(out) as z:
        return {k: z[k] for k in z.files}


def libcosim_time(n):
    """libcosim's double time point of step n (integer nanoseconds / 1e9)."""
    return (n * STEP_NS) / 1e9


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_libcosim_equals_the_fmpy_jacobi_loop(algorithm, fmus, wafer_bin, library, tmp_path):
    stop = 6.796  # the full scan: N = 6796 steps of 1 ms
    n_steps = round(stop / 1e-3)
    ctrl_fmu = controller_with_default(algorithm, wafer_bin, library, tmp_path)
    lc = run_libcosim(fmus, ctrl_fmu, n_steps * STEP_NS, tmp_path, plant_int={"noise_seed": SEED})
    assert lc["ignored_enumeration"], "libcosim now sees `algorithm`: set it directly instead"
    assert np.array_equal(lc["time_ns"], np.arange(n_steps + 1) * STEP_NS)

    settings = dict(controller={"algorithm": algorithm}, plant={"noise_seed": SEED}, stop=stop)
    ours = jacobi_loop(fmus, **settings)
    same_time = jacobi_loop(fmus, time_of=libcosim_time, **settings)

    pairs = [
        ("trajectory.position", "reference"),
        ("plant.position_measured", "measured"),
        ("plant.position", "position"),
        ("controller.current", "current"),
    ]
    # 1. With libcosim's time points and step sizes our master reproduces libcosim exactly.
    for lc_name, col in pairs:
        assert np.array_equal(lc[lc_name], same_time[col]), f"{lc_name} differs from the fmpy loop on libcosim's time grid"

    # 2. Against t_n = n h. The grids differ in the last bit of some time points (9 * 0.001 !=
    # 0.009); every FMU reads a point within 1e-6 of a period of its grid as that grid instant
    # (docs/model.md §1.4), so the two masters agree bit for bit, for every algorithm.
    e_lc = lc["plant.position_measured"] - lc["trajectory.position"]
    for lc_name, col in pairs:
        assert np.array_equal(lc[lc_name], ours[col]), f"{lc_name} differs between libcosim and t_n = n h"
    assert rms(e_lc) == rms(ours["error"])
    for lc_name, col in pairs:
        final = lc[f"last.{lc_name}"][0]
        assert final == lc[lc_name][-1] == ours[col][-1], f"final {lc_name}"

    # 3. Jacobi: the inputs used during the step to t_{n+1} are the outputs at t_n.
    assert np.array_equal(lc["controller.position_measured"][1:], lc["plant.position_measured"][:-1])
    assert np.array_equal(lc["plant.current"][1:], lc["controller.current"][:-1])
    # ... and the controller's one-sample delay on top: the output at t = 0 is the start value,
    # and the one at t = 1 ms is sample 0's command, computed from the inputs at t = 0 alone
    # (whatever the plant did during the first step).
    assert lc["controller.current"][0] == 0.0
    assert lc["controller.current"][1] == ours["current"][1]
