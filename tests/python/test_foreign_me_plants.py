"""Plants that are not the project's own, as a design team would bring them: written in C
with a framework of their own (``tests/plants``), exported as FMI 2.0 Model Exchange only,
FMI 3.0 Model Exchange only and FMI 3.0 Co-Simulation, with their own names and units
(a current command in mA or a force command in N, positions in mm).

* ``StiffStage``: a 30 us amplifier lag and a 1.5 kHz flexible mode (damping 0.03) on a
  10 kg carriage: stiff, no events.
* ``StickSlipStage``: stiction and Coulomb friction with the mode (stuck, sliding forward,
  sliding backward) as a discrete state switched by state events, a position sensor sampled
  every 0.5 ms (time events) and a crash limit that ends the simulation (a step event, then
  terminateSimulation).

Each archive passes fmpy's validator and fmutool's check; fmpy's CVode on the Model
Exchange archives and fmpy's doStep on the Co-Simulation archive agree with an
independent reference (the same equations in numpy, integrated by scipy's Radau at
rtol 1e-12, events located by ``solve_ivp``; ``foreign_plants.py``) within the tolerances
stated below, measured on these plants. The native master (``wafer-fmu simulate --plant``)
closes the project's loop around each archive and agrees with a reference loop that
replaces the plant FMU by the Radau integration: RMS error within 1e-6 relative, position
within 1e-10 m at every point.

``closed_loop()`` from Python runs each kind in process and equals the command bit for bit;
``tune --plant`` tunes PID against each kind. The FMI 2.0 Co-Simulation build (``cs2``, the
same C code and integrator) is the kind every master runs.
"""

from __future__ import annotations

import os
import re
import subprocess
import zipfile
from functools import lru_cache
from pathlib import Path

import fmpy
import numpy as np
import pytest
import scipy.linalg
from fmpy.validation import validate_fmu

import foreign_plants as fp
from conftest import load_csv, rms, tool

PLANT_IDS = tuple(fp.PLANTS)
STOP = 0.5  # s: standstill until 0.3 s, then the scan starts
ALGORITHMS = ("PID", "SMC")  # each reference loop costs tens of seconds of Radau at 1e-12

# fmpy's CVode at this relative tolerance on the Model Exchange archives (nominals of the
# states 1e-3 m, 1e-2 m/s, 1 N) against Radau at 1e-12. Measured largest deviations of the
# position: StiffStage 1.5e-16 m, StickSlipStage 5.1e-13 m (1e-10: 5.4e-15 m, 2.0e-11 m).
CVODE_RTOL = 1e-12
ME_TOLERANCE = {"StiffStage": 1e-14, "StickSlipStage": 1e-11}  # m
# The Co-Simulation archives' own RK4 (StiffStage h_int_s = 2 us, StickSlipStage 10 us,
# state events located by bisection): measured 1.2e-17 m and 1.2e-13 m.
CS_TOLERANCE = {"StiffStage": 1e-13, "StickSlipStage": 1e-12}  # m
# The master's accuracy target for the closed loop against the reference loop. Measured
# with its defaults (then CVODE BDF, rtol 1e-11, atol 1e-13 x nominal), PID and SMC: position
# within 5.7e-16 m (StiffStage) and 1.3e-13 m (StickSlipStage), RMS within 4.3e-10
# relative; the Co-Simulation archives within 1.9e-15 m and 1.2e-11 relative.
LOOP_RMS_RELATIVE = 1e-6
LOOP_POSITION = 1e-10  # m

# Open-loop inputs: (input, breaks [s], values held from each break, stop [s]).
OPEN_LOOP = {
    "StiffStage": ("i_cmd_mA", [0.0, 1e-3, 5e-3, 10e-3], [0.0, 1000.0, -1000.0, 0.0], 0.02),
    # Breaks loose forward, sticks (|F| < F_static), breaks loose backward, reverses, stops.
    "StickSlipStage": ("F_cmd_N", [0.0, 0.01, 0.05, 0.08, 0.12, 0.16], [0.0, 3.0, -0.5, -2.5, 1.0, 0.0], 0.2),
}


@pytest.fixture(scope="session")
def plants(tmp_path_factory) -> dict[tuple[str, str], Path]:
    return fp.build_all(tmp_path_factory.mktemp("foreign-plants"))


def _md(path):
    return fmpy.read_model_description(str(path))


# --------------------------------------------------------------------------------------
# The archives
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("kind", fp.KINDS)
@pytest.mark.parametrize("plant_id", PLANT_IDS)
def test_archive_is_valid(plants, plant_id, kind):
    path = plants[plant_id, kind]
    assert validate_fmu(str(path)) == []
    md = _md(path)
    plant = fp.PLANTS[plant_id]
    assert md.fmiVersion == ("2.0" if kind.endswith("2") else "3.0")
    if kind in fp.ME_KINDS:
        assert md.coSimulation is None and md.modelExchange.modelIdentifier == plant_id
        assert [d.variable.name for d in md.derivatives] == [f"der({s.name})" for s in plant.states]
        assert [d.variable.derivative.name for d in md.derivatives] == [s.name for s in plant.states]
        n_ind = len(plant.indicators)
        if kind == "me2":
            assert md.numberOfEventIndicators == n_ind
        else:
            assert [z.variable.name for z in md.eventIndicators] == [z.name for z in plant.indicators]
    else:
        assert md.modelExchange is None and md.coSimulation.modelIdentifier == plant_id
    with zipfile.ZipFile(path) as z:
        names = z.namelist()
    platform = "linux64" if kind.endswith("2") else "x86_64-linux"
    assert sorted(names) == ["binaries/" + platform + f"/{plant_id}.so", "modelDescription.xml"]


@pytest.mark.parametrize("kind", ("me2", "me3", "cs3"))
@pytest.mark.parametrize("plant_id", PLANT_IDS)
def test_fmutool_check(plants, plant_id, kind):
    p = subprocess.run([tool("fmutool"), "-input", str(plants[plant_id, kind]), "-check"],
                       capture_output=True, text=True, timeout=120)
    out = p.stdout + p.stderr
    assert p.returncode == 0, out
    version = "2" if kind.endswith("2") else "3"
    assert f"No semantic error against the FMI-{version} standard" in out, out
    assert "ERROR" not in out, out


def test_table_writes_header_and_xml_alike():
    """The C header and the XML take every value reference from the same table."""
    for plant in fp.PLANTS.values():
        header = fp.vars_header(plant)
        for kind in fp.KINDS:
            xml = fp.model_description(plant, kind)
            for name, vr in re.findall(r'name="([^"]+)" valueReference="(\d+)"', xml):
                assert f"#define VR_{fp._c_name(name)} {vr}\n" in header, (plant.id, kind, name)


# --------------------------------------------------------------------------------------
# fmpy against the Radau reference
# --------------------------------------------------------------------------------------


def _fmpy_run(path, plant_id, kind, start_values=None):
    name, breaks, values, stop = OPEN_LOOP[plant_id]
    common = dict(start_time=0.0, stop_time=stop, output_interval=1e-4, start_values=start_values or {},
                  input=fp.piecewise_input(name, breaks, values, stop),
                  output=list(fp.REFERENCES[plant_id].outputs))
    if kind in fp.ME_KINDS:
        return fmpy.simulate_fmu(str(path), fmi_type="ModelExchange", solver="CVode",
                                 relative_tolerance=CVODE_RTOL, **common)
    return fmpy.simulate_fmu(str(path), fmi_type="CoSimulation", **common)


@lru_cache(maxsize=None)
def _open_loop_reference(plant_id: str, times: tuple) -> dict:
    _, breaks, values, _ = OPEN_LOOP[plant_id]
    return fp.open_loop(plant_id, breaks, values, np.array(times))


def _compare_open_loop(plants, plant_id, kind):
    res = _fmpy_run(plants[plant_id, kind], plant_id, kind)
    t = res["time"]
    ref = _open_loop_reference(plant_id, tuple(t))
    dev = np.max(np.abs(res["x_mm"] - ref["x_mm"])) * 1e-3
    span = np.max(np.abs(ref["x_mm"])) * 1e-3
    print(f"{plant_id} {kind}: largest deviation of the position from Radau {dev:.3e} m (range {span:.3e} m)")
    assert span > 1e-5, "the stage hardly moves: the comparison is not of two zeros"
    return res, ref, dev


@pytest.mark.parametrize("kind", fp.ME_KINDS)
@pytest.mark.parametrize("plant_id", PLANT_IDS)
def test_cvode_matches_radau(plants, plant_id, kind):
    res, ref, dev = _compare_open_loop(plants, plant_id, kind)
    assert dev <= ME_TOLERANCE[plant_id]
    if plant_id == "StickSlipStage":
        _check_discrete(res, ref)


@pytest.mark.parametrize("plant_id", PLANT_IDS)
def test_co_simulation_matches_radau(plants, plant_id):
    res, ref, dev = _compare_open_loop(plants, plant_id, "cs3")
    assert dev <= CS_TOLERANCE[plant_id]
    if plant_id == "StickSlipStage":
        _check_discrete(res, ref)


def _check_discrete(res, ref):
    """The friction mode and the held samples, away from the instants of an event (where
    fmpy records the values before and after it at the same time)."""
    t = res["time"]
    at_event = np.zeros(len(t), bool)
    at_event[1:] |= np.diff(t) == 0
    at_event[:-1] |= np.diff(t) == 0
    p = fp.STICK_SLIP.defaults()
    k = (t - p["t_phase_s"]) / p["T_sample_s"]
    at_event |= np.abs(k - np.round(k)) < 1e-6
    away = ~at_event
    assert np.all(res["mode"][away] == ref["mode"][away])
    assert np.max(np.abs(res["x_meas_mm"][away] - ref["x_meas_mm"][away])) * 1e-3 <= 1e-11
    # Every mode of the scenario is visited: stuck, forward, backward.
    assert set(ref["mode"]) == {-1.0, 0.0, 1.0}
    # Held: constant between two samples (0.25 ms + k 0.5 ms).
    inside = away & (t > 0.03025) & (t < 0.03075)
    assert len(set(res["x_meas_mm"][inside])) == 1


def test_stiff_reference_matches_the_exact_solution():
    """StiffStage is linear: Radau agrees with the matrix exponential of the same A, B."""
    name, breaks, values, stop = OPEN_LOOP["StiffStage"]
    t_out = np.linspace(0.0, stop, 201)
    radau = fp.open_loop("StiffStage", breaks, values, t_out)["x_mm"] * 1e-3
    ref = fp.StiffReference()
    n = 5
    M = np.zeros((n + 1, n + 1))
    M[:n, :n] = ref.A
    exact, y, t = [], np.zeros(n), 0.0
    grid = np.unique(np.concatenate([t_out, breaks]))
    at = {}
    for tn in grid:
        if tn > t:
            j = int(np.searchsorted(breaks, t, side="right")) - 1
            M[:n, n] = ref.B * values[j]
            y = (scipy.linalg.expm(M * (tn - t)) @ np.append(y, 1.0))[:n]
            t = tn
        at[tn] = y[0]
    exact = np.array([at[tn] for tn in t_out])
    dev = np.max(np.abs(radau - exact))
    print(f"StiffStage: Radau against the matrix exponential: {dev:.3e} m")
    assert dev < 1e-15


@pytest.mark.parametrize("kind", ("me2", "me3", "cs3"))
def test_crash_limit_terminates(plants, kind):
    """Beyond x_crash_mm the plant asks for the end of the simulation (Model Exchange:
    completedIntegratorStep requests an event, whose update sets terminateSimulation); fmpy
    stops there, at the instant the reference crosses the limit."""
    crash = {"x_crash_mm": 0.2}
    res = _fmpy_run(plants["StickSlipStage", kind], "StickSlipStage", kind, start_values=crash)
    name, breaks, values, stop = OPEN_LOOP["StickSlipStage"]
    ref = fp.StickSlipReference(**crash)
    t = 0.0
    with pytest.raises(fp.PlantTerminated) as info:
        for j, b in enumerate(breaks[1:] + [stop]):
            ref.step(t, b - t, values[j])
            t = b
    t_ref = info.value.time
    t_end = res["time"][-1]
    print(f"{kind}: terminated at {t_end} s, the reference crosses the limit at {t_ref} s")
    assert t_end < stop
    # fmpy ends the result at the output point (every 1e-4 s) of the step that terminated.
    assert abs(t_end - t_ref) <= 1e-4 + 1e-9


# --------------------------------------------------------------------------------------
# The native master
# --------------------------------------------------------------------------------------


@lru_cache(maxsize=None)
def _help(wafer_bin: Path, command: str) -> str:
    p = subprocess.run([str(wafer_bin), command, "--help"], capture_output=True, text=True, timeout=60)
    return p.stdout + p.stderr


def interface_args(wafer_bin: Path, kind: str, command: str = "simulate") -> list[str]:
    """The options that bind an archive of this kind as the plant: the interface named
    explicitly (``cs2`` without it, as any master takes an FMI 2.0 Co-Simulation plant)."""
    if kind == "cs2":
        return []
    return ["--plant-interface", "me" if kind in fp.ME_KINDS else "cs"]


def simulate(wafer_bin, fmus, plant, plant_id, kind, algorithm, tmp_path, extra=(), check=True):
    csv = tmp_path / f"{plant_id}_{kind}_{algorithm}.csv"
    cmd = [str(wafer_bin), "simulate", "--fmus", str(fmus["WaferStageController"].parent), "--plant", str(plant),
           *interface_args(wafer_bin, kind), *fp.map_args(plant_id), "--set", f"controller.algorithm={algorithm}",
           "--stop", repr(STOP), "--csv", str(csv), *extra]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    if check:
        assert p.returncode == 0, f"{' '.join(cmd)}:\n{p.stdout}{p.stderr}"
    return p, csv


_LOOPS: dict = {}


def reference_loop(fmus, plant_id, algorithm):
    key = (plant_id, algorithm)
    if key not in _LOOPS:
        _LOOPS[key] = fp.reference_loop(fmus, plant_id, algorithm, STOP)
    return _LOOPS[key]


@pytest.mark.parametrize("algorithm", ALGORITHMS)
@pytest.mark.parametrize("kind", ("me2", "me3", "cs3", "cs2"))
@pytest.mark.parametrize("plant_id", PLANT_IDS)
def test_simulate_matches_the_reference_loop(wafer_bin, fmus, plants, tmp_path, plant_id, kind, algorithm):
    interface_args(wafer_bin, kind)
    ref = reference_loop(fmus, plant_id, algorithm)
    _, csv = simulate(wafer_bin, fmus, plants[plant_id, kind], plant_id, kind, algorithm, tmp_path)
    got = load_csv(csv)
    assert np.array_equal(got["time"], ref["time"])
    r_ref, r_got = rms(ref["error"]), rms(got["error"])
    dev = np.max(np.abs(got["position"] - ref["position"]))
    dev_meas = np.max(np.abs(got["measured"] - ref["measured"]))
    print(f"{plant_id} {kind} {algorithm}: RMS {r_got:.9e} m (reference {r_ref:.9e} m, relative "
          f"{abs(r_got - r_ref) / r_ref:.2e}); position {dev:.3e} m, measured {dev_meas:.3e} m")
    # The loop is stable and tracks: the scan's error stays far below its 5 mm travel.
    assert 1e-8 < r_ref < 1e-4 and np.max(np.abs(ref["position"])) > 1e-3
    assert abs(r_got - r_ref) <= LOOP_RMS_RELATIVE * r_ref
    assert dev <= LOOP_POSITION
    assert dev_meas <= LOOP_POSITION
    assert np.max(np.abs(got["reference"] - ref["reference"])) == 0.0


@pytest.mark.parametrize("algorithm", ("PID", "ANN_FSA"))
@pytest.mark.parametrize("kind", ("me2", "me3", "cs3", "cs2"))
def test_the_true_error_is_the_stages_and_the_error_the_sensors(wafer_bin, fmus, plants, tmp_path, kind, algorithm):
    """StickSlipStage's sensor is sampled every 0.5 ms at 0.25 ms + k 0.5 ms and held: at each
    1 ms point it reads the carriage 0.25 ms late. The command reports both errors, named
    apart: ``error`` (measured - reference) and ``true_error`` (the mapped true position -
    reference), each equal to the reference loop's, which computes both from its own
    integration of the same equations."""
    interface_args(wafer_bin, kind)
    ref = reference_loop(fmus, "StickSlipStage", algorithm)
    p, csv = simulate(wafer_bin, fmus, plants["StickSlipStage", kind], "StickSlipStage", kind, algorithm, tmp_path)
    got = load_csv(csv)
    for col in ("error", "true_error"):
        dev = np.max(np.abs(got[col] - ref[col]))
        assert dev <= LOOP_POSITION, f"{kind} {algorithm}: {col} deviates from the reference loop's by {dev:.3e} m"
        assert abs(rms(got[col]) - rms(ref[col])) <= LOOP_RMS_RELATIVE * rms(ref[col]), col
    assert np.array_equal(got["error"], got["measured"] - got["reference"])
    assert np.array_equal(got["true_error"], got["position"] - got["reference"])
    # The two differ by the sensor's lag: x(t) - x(t - 0.25 ms), about a quarter of the
    # carriage's travel per 1 ms step (micrometres once the scan moves).
    lag = got["true_error"] - got["error"]
    quarter_step = np.abs(np.diff(got["position"])) / 4
    assert np.max(np.abs(lag)) > 1e-7, f"{kind}: the sensor's lag {np.max(np.abs(lag)):.3e} m is not seen"
    assert abs(np.max(np.abs(lag)) / np.max(quarter_step) - 1) <= 0.05, (np.max(np.abs(lag)), np.max(quarter_step))
    printed = dict(kv.split("=") for kv in p.stdout.split())
    assert float(printed["rms_true_error_m"]) == pytest.approx(rms(got["true_error"]), rel=1e-12)
    assert float(printed["peak_true_error_m"]) == np.max(np.abs(got["true_error"]))
    assert float(printed["rms_error_m"]) == pytest.approx(rms(got["error"]), rel=1e-12)
    print(f"StickSlipStage {kind} {algorithm}: RMS error {float(printed['rms_error_m']):.4e} m, "
          f"true error {float(printed['rms_true_error_m']):.4e} m, the sensor's lag up to {np.max(np.abs(lag)):.3e} m")


@pytest.mark.parametrize("kind", ("me2", "me3", "cs3", "cs2"))
def test_sensor_samples_on_the_communication_points(wafer_bin, fmus, plants, tmp_path, kind):
    """StickSlipStage with t_phase_s = 0: a sample (time event) at every communication
    point, where the reading the controller gets is the one after the event: the
    reference loop takes the sample at the end of the step too."""
    interface_args(wafer_bin, kind)
    key = ("StickSlipStage", "PID", "t_phase_s=0")
    if key not in _LOOPS:
        _LOOPS[key] = fp.reference_loop(fmus, "StickSlipStage", "PID", STOP, plant_params={"t_phase_s": 0.0})
    ref = _LOOPS[key]
    _, csv = simulate(wafer_bin, fmus, plants["StickSlipStage", kind], "StickSlipStage", kind, "PID", tmp_path,
                      extra=("--plant-set", "t_phase_s=0"))
    got = load_csv(csv)
    dev = np.max(np.abs(got["measured"] - ref["measured"]))
    print(f"StickSlipStage {kind}, samples on the communication points: measured {dev:.3e} m")
    # At a sample instant the reading is the position there (no 0.25 ms delay).
    assert np.max(np.abs(ref["measured"] - ref["position"])) <= 1e-17  # mm -> m rounding
    assert dev <= LOOP_POSITION
    assert abs(rms(got["error"]) - rms(ref["error"])) <= LOOP_RMS_RELATIVE * rms(ref["error"])


@lru_cache(maxsize=None)
def _crash_time(fmus_key) -> float:
    """When the reference loop's carriage passes the 2 mm crash limit (PID)."""
    with pytest.raises(fp.PlantTerminated) as info:
        fp.reference_loop(dict(fmus_key), "StickSlipStage", "PID", STOP, plant_params={"x_crash_mm": 2.0})
    return info.value.time


@pytest.mark.parametrize("kind", ("me2", "me3", "cs3", "cs2"))
def test_simulate_reports_the_plants_termination(wafer_bin, fmus, plants, tmp_path, kind):
    """StickSlipStage beyond its crash limit (2 mm, reached at about 0.4 s) ends the run with
    an error (exit status 1) that gives the communication point and the plant's message, at
    the instant the reference loop crosses the limit: within the plant's own step past it
    (Model Exchange: the integrator step whose completedIntegratorStep found it; Co-Simulation:
    one RK4 substep, 1e-5 s)."""
    t_ref = _crash_time(tuple(sorted(fmus.items())))
    p, _ = simulate(wafer_bin, fmus, plants["StickSlipStage", kind], "StickSlipStage", kind, "PID", tmp_path,
                    extra=("--plant-set", "x_crash_mm=2"), check=False)
    out = p.stdout + p.stderr
    assert p.returncode == 1, out
    assert "beyond the crash limit x_crash_mm = 2 mm" in out, out
    at = float(re.search(r"error: at t = (\S+) s", out).group(1))
    assert at == pytest.approx(np.floor(t_ref / 1e-3) * 1e-3, abs=1e-9), f"reference crossing at {t_ref} s:\n{out}"
    ended = float(re.search(r"terminateSimulation at t = (\S+) s", out).group(1))
    print(f"{kind}: the reference crosses at {t_ref} s, the plant ended at {ended} s")
    assert t_ref - 1e-9 <= ended <= t_ref + 1e-5, f"reference crossing at {t_ref} s:\n{out}"


@pytest.mark.parametrize("kind", ("me2", "me3", "cs3", "cs2"))
def test_tune_with_a_foreign_plant(wafer_bin, fmus, plants, tmp_path, kind):
    plant = plants["StiffStage", kind]
    out = tmp_path / "tuned.toml"
    cmd = [str(wafer_bin), "tune", "--controller", "PID", "--fmus", str(fmus["WaferStageController"].parent),
           "--plant", str(plant), *interface_args(wafer_bin, kind, "tune"), *fp.map_args("StiffStage"),
           "--iterations", "5", "--out", str(out)]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
    text = p.stdout + p.stderr
    assert p.returncode == 0, f"{' '.join(cmd)}:\n{text}"
    assert out.is_file() and "[controller]" in out.read_text(), text
    print(text)
    # "PID: worst-case RMS of the measured error over the plant StiffStage as set up (Case 1)
    # 11.5429 um -> 5.0641 um"
    found = re.search(r"RMS of the measured error over the plant StiffStage.*?([0-9.]+) um -> ([0-9.]+) um", text)
    assert found, text
    start, tuned = map(float, found.groups())
    # Nelder-Mead's simplex holds its start, so "not worse" would pass a tuner that never
    # moves: it must find a tenth less at least (measured: about half).
    assert tuned < 0.9 * start, text


@pytest.mark.parametrize("kind", ("me2", "me3", "cs3", "cs2"))
@pytest.mark.parametrize("plant_id", PLANT_IDS)
def test_closed_loop_from_python_equals_the_command(wafer_bin, fmus, plants, tmp_path, plant_id, kind):
    """``wafer_fmu.closed_loop`` with each kind of foreign plant: the command's trace, bit for bit."""
    from wafer_fmu import closed_loop

    _, csv = simulate(wafer_bin, fmus, plants[plant_id, kind], plant_id, kind, "PID", tmp_path)
    cli = load_csv(csv)
    r = closed_loop(controller=fmus["WaferStageController"], plant=plants[plant_id, kind], map=fp.MAPS[plant_id],
                    start_values={"controller.algorithm": "PID"}, stop=STOP,
                    plant_interface=None if kind == "cs2" else ("me" if kind in fp.ME_KINDS else "cs"))
    for column, values in cli.items():
        assert np.array_equal(r[column], values), f"{plant_id} {kind}: {column} differs from the command's"


@pytest.mark.parametrize("kind", ("me2", "me3", "cs3", "cs2"))
def test_a_loaded_loop_runs_like_the_command_run_after_run(wafer_bin, fmus, plants, tmp_path, kind):
    """``wafer_fmu.Loop`` opens the archives once; each run is the command's with the same
    settings, bit for bit, whatever ran before it on the same loop: a run with other start
    values, a bad start value (ValueError, nothing run) and a plant that stops the run (the
    crash limit: WaferFmuError with the plant's message and the time)."""
    from wafer_fmu import Loop, WaferFmuError

    plant = plants["StickSlipStage", kind]
    interface = None if kind == "cs2" else ("me" if kind in fp.ME_KINDS else "cs")
    loop = Loop(plant=plant, map=fp.MAPS["StickSlipStage"], controller=fmus["WaferStageController"],
                plant_interface=interface)
    assert "StickSlipStage" in repr(loop) and loop.summary().startswith("StickSlipStage, FMI ")
    runs = [("PID", {"m_kg": 12.0}), ("ANN_FSA", {"m_kg": 8.5, "F_coulomb_N": 0.5}), ("PID", {"m_kg": 12.0})]
    got = []
    for i, (algorithm, values) in enumerate(runs):
        if i == 1:
            with pytest.raises(ValueError, match=r"--plant-set m_kgg=1\.0: the plant StickSlipStage has no variable"):
                loop.run({"controller.algorithm": algorithm, "plant.m_kgg": 1.0}, stop=STOP)
            with pytest.raises(WaferFmuError, match="x_crash_mm") as e:
                loop.run({"controller.algorithm": "PID", "plant.x_crash_mm": 0.5}, stop=STOP)
            assert e.value.time is not None and 0.3 < e.value.time < STOP, e.value
        r = loop.run({"controller.algorithm": algorithm, "plant": values}, stop=STOP)
        extra = [a for k, v in values.items() for a in ("--plant-set", f"{k}={v!r}")]
        (tmp_path / str(i)).mkdir()
        _, csv = simulate(wafer_bin, fmus, plant, "StickSlipStage", kind, algorithm, tmp_path / str(i), extra=extra)
        cli = load_csv(csv)
        for column, want in cli.items():
            assert np.array_equal(r[column], want), f"{kind} run {i} ({algorithm}, {values}): {column} differs"
        got.append(r)
    assert all(np.array_equal(got[0][c], got[2][c]) for c in got[0]), "the same settings gave another trace"
    assert not np.array_equal(got[0]["error"], got[1]["error"])


@pytest.mark.parametrize("kind", ("me2", "me3", "cs2"))
def test_plant_without_binary_is_refused(wafer_bin, fmus, tmp_path, kind):
    broken = fp.build("StiffStage", kind, tmp_path, binary=False)
    p, csv = simulate(wafer_bin, fmus, broken, "StiffStage", kind, "PID", tmp_path, check=False)
    out = p.stdout + p.stderr
    platform = "linux64" if kind.endswith("2") else "x86_64-linux"
    assert p.returncode != 0 and not csv.exists(), out
    assert f"binaries/{platform}/StiffStage.so" in out, out


@pytest.mark.parametrize("kind", ("me2", "me3", "cs3", "cs2"))
def test_mapping_to_a_missing_variable_is_refused(wafer_bin, fmus, plants, tmp_path, kind):
    csv = tmp_path / "never.csv"
    cmd = [str(wafer_bin), "simulate", "--fmus", str(fmus["WaferStageController"].parent),
           "--plant", str(plants["StiffStage", kind]), *interface_args(wafer_bin, kind),
           "--map", "current=i_cmd_mA*1000", "--map", "position_measured=x_um*0.001", "--csv", str(csv)]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    out = p.stdout + p.stderr
    assert p.returncode != 0 and not csv.exists(), out
    assert "x_um" in out and "x_mm" in out, out  # the missing name, and the outputs there are


# --------------------------------------------------------------------------------------
# The plants' own checks (their FMI glue)
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("kind", fp.ME_KINDS)
def test_the_plant_refuses_misuse_with_a_message(plants, kind, capfd):
    """A bad parameter at the end of initialization, a parameter set while running, a
    calculated variable set, an unknown value reference: each call fails and the plant's
    message (through the host's logger) names the variable."""
    from fmpy import extract
    from fmpy.fmi2 import FMU2Model
    from fmpy.fmi3 import FMU3Model

    path = plants["StickSlipStage", kind]
    md = _md(path)
    unzipped = extract(str(path))
    vr = fp.STICK_SLIP.vr

    def open_model():
        if kind == "me2":
            m = FMU2Model(guid=md.guid, unzipDirectory=unzipped, modelIdentifier="StickSlipStage", instanceName="p")
            m.instantiate()
            m.setupExperiment(startTime=0.0)
            return m, m.setReal, m.getReal
        m = FMU3Model(guid=md.guid, unzipDirectory=unzipped, modelIdentifier="StickSlipStage", instanceName="p")
        m.instantiate()
        return m, m.setFloat64, m.getFloat64

    def fails(call, *want):
        with pytest.raises(Exception):
            call()
        out = "".join(capfd.readouterr())
        for w in want:
            assert w in out, out

    m, set_, get = open_model()
    set_([vr("m_kg")], [-1.0])
    m.enterInitializationMode()
    fails(m.exitInitializationMode, "m_kg = -1", "expected > 0 kg")
    m.freeInstance()

    m, set_, get = open_model()
    m.enterInitializationMode()
    m.exitInitializationMode()
    fails(lambda: set_([vr("m_kg")], [5.0]), "m_kg can only be set before the end of initialization")
    fails(lambda: set_([vr("x_mm")], [5.0]), "x_mm is calculated by the plant")
    fails(lambda: set_([vr("F_cmd_N")], [float("nan")]), "F_cmd_N = nan is not finite")
    fails(lambda: get([999]), "value reference 999")
    m.terminate()
    m.freeInstance()
