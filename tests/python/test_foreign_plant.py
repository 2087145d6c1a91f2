"""The user's own plant in the loop: a stage that the project's code has never seen,
exported by another tool (pythonfmu, ``foreign_stage.py``): a force input F [N], positions
in millimetres, other names, Coulomb friction.

The reference is an fmpy loop written here, with the unit conversions spelled out. It must
equal, bit for bit:

* ``wafer-fmu simulate --plant ... --map current=F*33.2554 --map position_measured=x_meas_mm*0.001``,
* the Python API ``wafer_fmu.closed_loop`` with the same mapping;

and to 1e-9 of each signal's range the SSP package ``wafer-fmu export --ssp --plant ...`` run
by libcosim (its linear transformations do the unit conversions in their own order of
operations: measured 4e-10 of the current's range, 2e-14 of the position's).

``tune --plant`` finds gains better than its start, and every bad mapping or plant gets
a message that names it, before anything runs or is written.

pythonfmu's binary calls into the Python interpreter, which a native host does not have:
``wafer-fmu`` runs it with ``LD_PRELOAD`` of this interpreter's libpython and
``PYTHONPATH`` of its site-packages (``python_host_env``), as the README says.
"""

from __future__ import annotations

import os
import re
import site
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import numpy as np
import pytest
from conftest import ALGORITHMS, Slave, load_csv, rms, tool

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1] / "python"))
from wafer_fmu import closed_loop  # noqa: E402

KE = 33.2554
MAP = ["current=F*33.2554", "position_measured=x_meas_mm*0.001", "position=x_mm*0.001"]
MAP_DICT = {"current": "F*33.2554", "position_measured": "x_meas_mm*0.001", "position": "x_mm*0.001"}
STOP = 2.0


def python_host_env() -> dict[str, str]:
    """What a native host needs to run a pythonfmu FMU: libpython and pythonfmu."""
    libdir, ldlib = sysconfig.get_config_var("LIBDIR"), sysconfig.get_config_var("LDLIBRARY")
    lib = Path(libdir) / ldlib
    assert lib.is_file() and ldlib.endswith(".so"), f"this interpreter has no shared libpython ({lib})"
    return {**os.environ, "LD_PRELOAD": str(lib), "PYTHONPATH": os.pathsep.join(site.getsitepackages())}


@pytest.fixture(scope="module")
def stage(tmp_path_factory):
    d = tmp_path_factory.mktemp("foreign")
    (d / "foreign_stage.py").write_text((HERE / "foreign_stage.py").read_text())
    p = subprocess.run([tool("pythonfmu"), "build", "-f", "foreign_stage.py", "-d", str(d / "out"),
                        "--no-external-tool"], cwd=d, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stdout + p.stderr
    fmu = d / "out" / "ForeignStage.fmu"
    assert fmu.is_file()
    return fmu


def reference_loop(fmus, stage, algorithm, stop=STOP, plant_values=None):
    """Trajectory, our controller and the foreign stage, connected by hand (Jacobi, 1 ms)."""
    traj = Slave.open(fmus["ScanTrajectory"], "trajectory")
    ctrl = Slave.open(fmus["WaferStageController"], "controller")
    plnt = Slave.open(stage, "stage")
    try:
        ctrl.set("algorithm", algorithm)
        plnt.set_all(plant_values or {})
        n = int(round(stop / 1e-3))
        for s in (traj, ctrl, plnt):
            s.initialize(n * 1e-3)
        rows = []
        for k in range(n + 1):
            t = k * 1e-3
            r, v, a = (traj.get(x) for x in ("position", "velocity", "acceleration"))
            y = plnt.get("x_meas_mm") * 0.001  # mm -> m
            p = plnt.get("x_mm") * 0.001
            u = ctrl.get("current")
            rows.append((t, r, y, p, y - r, p - r, u))
            if k == n:
                break
            ctrl.fmu.setReal([ctrl.vr(x) for x in ("position_measured", "reference_position", "reference_velocity",
                                                    "reference_acceleration")], [y, r, v, a])
            plnt.fmu.setReal([plnt.vr("F")], [u * KE])  # A -> N
            for s in (traj, ctrl, plnt):
                s.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=1e-3)
    finally:
        for s in (traj, ctrl, plnt):
            s.close()
    a = np.array(rows)
    return {c: a[:, i] for i, c in enumerate(("time", "reference", "measured", "position", "error", "true_error", "current"))}


def close(got, want, what, tol=0.0):
    """Every signal of `got` equals `want`'s, bit for bit (`tol` 0) or within `tol` of its range."""
    for name in ("reference", "measured", "position", "error", "true_error", "current"):
        scale = np.max(np.abs(want[name]))
        assert scale > 0, f"{what}: {name} is zero"
        dev = np.max(np.abs(np.asarray(got[name]) - want[name]))
        if tol == 0.0:
            assert np.array_equal(np.asarray(got[name]), want[name]), f"{what}: {name} deviates by {dev:.3e}"
        assert dev <= tol * scale, f"{what}: {name} deviates by {dev:.3e} (range {scale:.3e})"


def simulate(wafer_bin, fmus, args, tmp_path, check=True):
    cmd = [str(wafer_bin), "simulate", "--fmus", str(fmus["WaferStageController"].parent), *args]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=python_host_env())
    if check:
        assert p.returncode == 0, f"{' '.join(cmd)}:\n{p.stdout}{p.stderr}"
    return p


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_simulate_with_the_foreign_plant_equals_the_hand_written_loop(wafer_bin, fmus, stage, tmp_path, algorithm):
    ref = reference_loop(fmus, stage, algorithm)
    assert 1e-8 < rms(ref["error"]) < 1e-4, rms(ref["error"])
    csv = tmp_path / "trace.csv"
    p = simulate(wafer_bin, fmus, ["--plant", str(stage), *[a for m in MAP for a in ("--map", m)],
                                   "--set", f"controller.algorithm={algorithm}", "--stop", str(STOP),
                                   "--csv", str(csv)], tmp_path)
    got = load_csv(csv)
    close(got, ref, f"simulate --plant ({algorithm})")
    printed = float(re.search(r"rms_error_m=(\S+)", p.stdout).group(1))
    assert abs(printed / rms(ref["error"]) - 1) <= 1e-9


@pytest.mark.parametrize("algorithm", ["PID", "ANN_FSA"])
def test_python_api_equals_the_hand_written_loop_and_the_cli(wafer_bin, fmus, stage, tmp_path, algorithm):
    ref = reference_loop(fmus, stage, algorithm, plant_values={"m_kg": 12.0})
    got = closed_loop(controller=fmus["WaferStageController"], plant=stage, map=MAP_DICT,
                      start_values={"controller.algorithm": algorithm, "plant": {"m_kg": 12.0}}, stop=STOP)
    close(got, ref, f"closed_loop ({algorithm})")
    csv = tmp_path / "cli.csv"
    simulate(wafer_bin, fmus, ["--plant", str(stage), *[a for m in MAP for a in ("--map", m)],
                               "--plant-set", "m_kg=12", "--set", f"controller.algorithm={algorithm}",
                               "--stop", str(STOP), "--csv", str(csv)], tmp_path)
    cli = load_csv(csv)
    for c in ("time", "reference", "measured", "position", "error", "true_error", "current"):
        assert np.array_equal(cli[c], got[c]), f"{c}: wafer-fmu simulate and closed_loop differ"


def test_the_ssp_with_the_foreign_plant_runs_in_libcosim(wafer_bin, fmus, stage, tmp_path):
    import json

    out = tmp_path / "ssp"
    lib = tmp_path / "lib"
    with zipfile.ZipFile(fmus["WaferStageController"]) as z:
        z.extract("binaries/linux64/WaferStageController.so", lib)
    p = subprocess.run([str(wafer_bin), "export", "--ssp", "--out", str(out), "--plant", str(stage),
                        *[a for m in MAP for a in ("--map", m)],
                        "--library", str(lib / "binaries/linux64/WaferStageController.so")],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stdout + p.stderr
    ssp = out / "WaferStageLoop.ssp"
    with zipfile.ZipFile(ssp) as z:
        assert "resources/ForeignStage.fmu" in z.namelist()
        assert z.read("resources/ForeignStage.fmu") == stage.read_bytes()
        ssd = z.read("SystemStructure.ssd").decode()
    assert '<ssc:LinearTransformation factor="33.2554" offset="0.0"/>' in ssd
    import fmpy
    from lxml import etree

    schema = etree.XMLSchema(file=str(Path(fmpy.__file__).parent / "ssp" / "schema" / "SystemStructureDescription.xsd"))
    assert schema.validate(etree.fromstring(ssd.encode())), "\n".join(str(e) for e in schema.error_log)
    assert '<ssc:LinearTransformation factor="0.001" offset="0.0"/>' in ssd
    n = int(round(STOP / 1e-3))
    npz = tmp_path / "lc.npz"
    cfg = {"ssp": str(ssp), "step_ns": 1_000_000, "stop_ns": n * 1_000_000, "out": str(npz),
           "observed": [["trajectory", "position"], ["plant", "x_meas_mm"], ["plant", "x_mm"],
                        ["controller", "current"], ["plant", "F"], ["controller", "position_measured"]]}
    r = subprocess.run([sys.executable, str(HERE / "libcosim_ssp.py"), json.dumps(cfg)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, (r.stdout + r.stderr)[-3000:]
    with np.load(npz) as z:
        lc = {k: z[k] for k in z.files}
    # The linear transformations convert the units on the connections.
    np.testing.assert_allclose(lc["plant.F"][1:], KE * lc["controller.current"][:-1], rtol=1e-15, atol=0)
    np.testing.assert_allclose(lc["controller.position_measured"][1:], 0.001 * lc["plant.x_meas_mm"][:-1],
                               rtol=1e-15, atol=0)
    got = {"reference": lc["trajectory.position"], "measured": lc["plant.x_meas_mm"] * 0.001,
           "position": lc["plant.x_mm"] * 0.001, "current": lc["controller.current"]}
    got["error"] = got["measured"] - got["reference"]
    got["true_error"] = got["position"] - got["reference"]
    close(got, reference_loop(fmus, stage, "ANN_FSA"), "libcosim SSP with the foreign plant", tol=1e-9)


def test_fmpy_simulate_ssp_ignores_linear_transformations(wafer_bin, fmus, stage, tmp_path):
    """fmpy 0.3.32 reads no ssc:LinearTransformation (README): the plant's F receives the
    current unscaled. This pins the limitation the README states."""
    from fmpy.ssp.simulation import simulate_ssp

    out = tmp_path / "ssp"
    lib = tmp_path / "lib"
    with zipfile.ZipFile(fmus["WaferStageController"]) as z:
        z.extract("binaries/linux64/WaferStageController.so", lib)
    p = subprocess.run([str(wafer_bin), "export", "--ssp", "--out", str(out), "--plant", str(stage),
                        *[a for m in MAP for a in ("--map", m)],
                        "--library", str(lib / "binaries/linux64/WaferStageController.so")],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    r = simulate_ssp(str(out / "WaferStageLoop.ssp"), stop_time=0.1, step_size=1e-3)
    assert np.array_equal(r["plant.F"], r["controller.current"]), "fmpy now applies the factor: update the README"


def test_tune_with_the_foreign_plant_improves_on_its_start(wafer_bin, fmus, stage, tmp_path):
    preset = tmp_path / "PID.toml"
    cmd = [str(wafer_bin), "tune", "--controller", "PID", "--fmus", str(fmus["WaferStageController"].parent),
           "--plant", str(stage), *[a for m in MAP for a in ("--map", m)], "--iterations", "6",
           "--out", str(preset)]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=python_host_env())
    assert p.returncode == 0, p.stdout + p.stderr
    m = re.search(r"worst-case RMS of the measured error over the plant ForeignStage as set up \(Case 1\) (\S+) um -> (\S+) um", p.stdout)
    assert m, p.stdout
    start, best = float(m.group(1)), float(m.group(2))
    assert best < 0.9 * start, f"tuning against the foreign plant: {start} um -> {best} um"
    text = preset.read_text()
    assert "the plant ForeignStage as set up" in text and 'algorithm = "PID"' in text


BAD_MAPS = [
    (["current=F*33.2554", "speed=x_mm"], "unknown role \"speed\"; expected one of current, position_measured, position"),
    (["current=G*33.2554", "position_measured=x_meas_mm*0.001"],
     "has no variable \"G\"; role current needs a Real input; the plant's inputs: F (Real)"),
    (["current=x_mm", "position_measured=x_meas_mm*0.001"], "x_mm is an output of the plant; role current needs a Real input"),
    (["current=F*33.2554", "position_measured=F"], "F is an input of the plant; role position_measured needs a Real output"),
    (["current=F*33.2554", "position_measured=steps_taken"], "steps_taken is of type Integer; role position_measured needs a Real output"),
    (["current=F*0", "position_measured=x_meas_mm"], "factor 0; expected a finite number other than 0"),
    (["current=F*nan", "position_measured=x_meas_mm"], "factor NaN; expected a finite number other than 0"),
    (["current=F*two", "position_measured=x_meas_mm"], "factor \"two\" is not a number"),
    (["current=F", "current=F*2", "position_measured=x_meas_mm"], "role current is mapped twice"),
    (["current=F"], "has no variable \"position_measured\""),
]


@pytest.mark.parametrize("bad, message", BAD_MAPS, ids=[m[:30] for _, m in BAD_MAPS])
def test_each_bad_mapping_gets_its_message_before_anything_runs(wafer_bin, fmus, stage, tmp_path, bad, message):
    csv = tmp_path / "never.csv"
    p = simulate(wafer_bin, fmus, ["--plant", str(stage), *[a for m in bad for a in ("--map", m)],
                                   "--csv", str(csv)], tmp_path, check=False)
    assert p.returncode != 0
    assert message in p.stderr, p.stderr
    assert not csv.exists()
    # The exporter refuses the same mapping before writing any file.
    out = tmp_path / "export"
    e = subprocess.run([str(wafer_bin), "export", "--ssp", "--out", str(out), "--plant", str(stage),
                        *[a for m in bad for a in ("--map", m)]], capture_output=True, text=True, timeout=60)
    assert e.returncode != 0 and message in e.stderr, e.stderr
    assert not out.exists() or not any(out.iterdir()), f"export wrote {sorted(out.iterdir())}"
    # And the Python API raises the same kind of message.
    if "--map" not in message and "mapped twice" not in message:
        with pytest.raises(ValueError):
            closed_loop(controller=fmus["WaferStageController"], plant=stage,
                        map=dict(m.split("=", 1) for m in bad))


def rewritten(stage, tmp_path, name, edit_xml=None, drop=None):
    """A copy of the stage archive with its modelDescription edited or entries dropped."""
    out = tmp_path / name
    with zipfile.ZipFile(stage) as src, zipfile.ZipFile(out, "w") as dst:
        for item in src.infolist():
            if drop and item.filename.startswith(drop):
                continue
            data = src.read(item.filename)
            if item.filename == "modelDescription.xml" and edit_xml:
                data = edit_xml(data.decode()).encode()
            dst.writestr(item, data)
    return out


def test_bad_plants_are_refused_with_what_was_expected(wafer_bin, fmus, stage, tmp_path):
    args = [a for m in MAP for a in ("--map", m)]
    not_zip = tmp_path / "notes.fmu"
    not_zip.write_text("not an archive")
    me_only = rewritten(stage, tmp_path, "me.fmu",
                        lambda x: re.sub(r"<CoSimulation\b", "<ModelExchange", x))
    no_linux = rewritten(stage, tmp_path, "nolinux.fmu", drop="binaries/linux64/")
    fmi3 = rewritten(stage, tmp_path, "fmi3.fmu", lambda x: x.replace('fmiVersion="2.0"', 'fmiVersion="3.0"'))
    cases = [
        (not_zip, "is not an FMU (not a zip archive"),
        # Declared Model Exchange only: run as Model Exchange, whose functions this binary lacks.
        (me_only, "me.fmu as Model Exchange: the binary does not export fmi2EnterEventMode"),
        (no_linux, "has no binary for this platform: expected binaries/linux64/ForeignStage.so"),
        (fmi3, "has no binary for this platform: expected binaries/x86_64-linux/ForeignStage.so"),
    ]
    for plant, message in cases:
        p = simulate(wafer_bin, fmus, ["--plant", str(plant), *args], tmp_path, check=False)
        assert p.returncode != 0 and message in p.stderr, f"{plant.name}: {p.stderr}"
    p = simulate(wafer_bin, fmus, ["--map", MAP[0]], tmp_path, check=False)
    assert p.returncode != 0 and "--map and --plant-set need --plant" in p.stderr, p.stderr
    p = simulate(wafer_bin, fmus, ["--plant", str(stage), *args, "--plant-set", "mass=3"], tmp_path, check=False)
    assert p.returncode != 0 and "has no variable \"mass\"; its parameters: m_kg" in p.stderr, p.stderr
    p = simulate(wafer_bin, fmus, ["--plant", str(stage), *args, "--set", "plant.mass=3"], tmp_path, check=False)
    assert p.returncode != 0 and "--plant-set" in p.stderr, p.stderr


def test_a_failing_plant_stops_the_run_with_its_message_and_the_time(wafer_bin, fmus, stage, tmp_path):
    args = ["--plant", str(stage), *[a for m in MAP for a in ("--map", m)], "--stop", "0.5"]
    p = simulate(wafer_bin, fmus, [*args, "--plant-set", "fail_after=0.25"], tmp_path, check=False)
    assert p.returncode != 0
    assert "at t = 0.25 s, plant:" in p.stderr and "stage hit its end stop at t = 0.25" in p.stderr, p.stderr
    p = simulate(wafer_bin, fmus, [*args, "--plant-set", "nan_after=0.1"], tmp_path, check=False)
    assert p.returncode != 0
    assert "at t = 0.1 s, the plant's output x_meas_mm = NaN is not finite" in p.stderr, p.stderr


def test_tune_says_which_error_it_minimises(wafer_bin, fmus, stage, tmp_path):
    """``--objective true`` minimises the true error and says so in its line and in the
    preset; it needs a true position mapped; an unknown objective names the two."""
    base = [str(wafer_bin), "tune", "--controller", "PID", "--fmus", str(fmus["WaferStageController"].parent),
            "--plant", str(stage), "--iterations", "2"]
    preset = tmp_path / "PID.toml"
    maps = [a for m in MAP for a in ("--map", m)]
    p = subprocess.run([*base, *maps, "--objective", "true", "--out", str(preset)], capture_output=True, text=True,
                       timeout=600, env=python_host_env())
    assert p.returncode == 0, p.stdout + p.stderr
    assert "worst-case RMS of the true error over the plant ForeignStage" in p.stdout, p.stdout
    assert "# Worst RMS true error (true position - reference) over the plant ForeignStage" in preset.read_text()
    no_position = [a for m in MAP[:2] for a in ("--map", m)]
    p = subprocess.run([*base, *no_position, "--objective", "true"], capture_output=True, text=True, timeout=120,
                       env=python_host_env())
    assert p.returncode == 1 and "--objective true: the plant ForeignStage has no true position mapped; give it " \
        "with --map position=NAME*FACTOR" in p.stderr, p.stderr
    p = subprocess.run([*base, *maps, "--objective", "sideways"], capture_output=True, text=True, timeout=120,
                       env=python_host_env())
    assert p.returncode == 1 and "--objective sideways: expected measured (measured position - reference) or true " \
        "(true position - reference)" in p.stderr, p.stderr
