"""``wafer-fmu analyze`` on a plant of the user's.

* a linear model (``--linear-model``, a two-mass stage with a flexible mode): margins and
  crossover equal python-control's on the same model (``ss``, ``c2d(..., "zoh")``, the z^-1
  delay and the PID's C(z) from ``transfer_functions.toml``), to 1e-6 relative;
* the response measured through the project's WaferStagePlant with its effects off equals
  the analytic ZOH response of M p'' = Ke i - Kv p' within 0.1 dB and 1 degree up to half
  the Nyquist frequency;
* the foreign C plant StiffStage (never seen by the project's code) shows its 1.5 kHz mode
  within 1 %, through each of its FMU kinds;
* the linearised source (the plant's directional derivatives at the operating point) equals
  the measured response within 0.1 dB and 1 degree up to half the Nyquist frequency: with the
  effects off at standstill, and with the Coulomb friction on at the scan velocity (at
  standstill its tanh slope Fc/v_c = 2000 N s/m makes the linearisation a damped model that
  holds only for |v| << v_c = 0.1 mm/s, which no multisine stays within); its margins equal
  python-control's on the same A, B, C, D to 1e-6;
* ``tune --plant`` on StiffStage with its mode moved to 70 Hz (3 of its 10 kg on the spring):
  the paper's PID (30 Hz) keeps PM >= 30 deg on the nominal model but not on that plant, tune
  penalises it and its result keeps the floors there, and the margins it prints are those of
  ``analyze --plant`` for the same gains.
"""

from __future__ import annotations

import csv
import re
import subprocess
import tomllib

import control
import numpy as np
import pytest
from conftest import LINEAR_PLANT, dist_dir

import foreign_plants as fp


def run(wafer_bin, *args):
    p = subprocess.run([str(wafer_bin), "analyze", *map(str, args)], capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    return p.stdout


def figures(out):
    with open(out / "analysis.csv") as f:
        return {(r["loop"], r["name"]): float(r["plant"]) if r["plant"] else None for r in csv.DictReader(f)}


def two_mass(f_mode=180.0, zeta=0.05):
    m1, m2, c, kf = 9.0, 1.0, 14.196, 33.2554
    mu = m1 * m2 / (m1 + m2)
    w = 2 * np.pi * f_mode
    k, d = mu * w * w, 2 * zeta * w * mu
    a = [[0, 1, 0, 0], [-k / m1, -(c + d) / m1, k / m1, d / m1], [0, 0, 0, 1], [k / m2, d / m2, -k / m2, -d / m2]]
    return np.array(a), np.array([0, kf / m1, 0, 0]), np.array([1.0, 0, 0, 0])


def test_a_linear_models_margins_equal_python_control(wafer_bin, tmp_path):
    a, b, c = two_mass()
    model = tmp_path / "two_mass.toml"
    rows = ", ".join("[" + ", ".join(repr(float(x)) for x in r) + "]" for r in a)
    model.write_text(f"a = [{rows}]\nb = {[float(x) for x in b]}\nc = {[float(x) for x in c]}\nd = 0.0\n")
    out = tmp_path / "out"
    printed = run(wafer_bin, "--linear-model", model, "--out", out)
    assert "| PID | phase_margin |" in printed
    ours = figures(out)
    tf = tomllib.loads((out / "transfer_functions.toml").read_text())
    dt = tf["sample_period"]
    plant = control.c2d(control.ss(a, b.reshape(-1, 1), c.reshape(1, -1), 0), dt, method="zoh")
    delay = control.tf([1], [1, 0], dt)
    for key, loop in [("pid", "pid_controller"), ("smc", "smc_controller")]:
        C = control.tf(tf[loop]["num"], tf[loop]["den"], dt)
        L = delay * C * control.tf(plant)
        gm, pm, sm, w180, wc, wstab = control.stability_margins(L, returnall=True)
        i = int(np.argmin(np.abs(pm)))
        assert ours[(key, "phase_margin")] == pytest.approx(pm[i], rel=1e-6), key
        assert ours[(key, "crossover_frequency")] == pytest.approx(wc[i] / (2 * np.pi), rel=1e-6), key
        j = int(np.argmin(np.abs(np.log(gm))))
        assert ours[(key, "gain_margin")] == pytest.approx(20 * np.log10(gm[j]), rel=1e-6), key
        assert ours[(key, "phase_crossover_frequency")] == pytest.approx(w180[j] / (2 * np.pi), rel=1e-6), key
    modes = [v for (loop, name), v in ours.items() if name == "mode_frequency"]
    assert modes == [pytest.approx(180.0, rel=1e-3)], modes


def test_the_measured_response_of_the_project_plant_is_the_analytic_one(wafer_bin, tmp_path):
    settings = [a for k, v in LINEAR_PLANT.items() for a in ("--plant-set", f"{k}={v}")]
    printed = run(wafer_bin, "--plant", dist_dir() / "WaferStagePlant.fmu", *settings, "--response", "measured",
                  "--out", tmp_path)
    assert "measured" in printed and "| PID | phase_margin |" in printed
    ke, kv, m = 33.2554, 14.196, 10.0
    with open(tmp_path / "measured.csv") as f:
        rows = [r for r in csv.DictReader(f) if float(r["step_s"]) == 1e-3]
    dt = 1e-3
    exact = control.c2d(control.tf([ke / m], [1, kv / m, 0]), dt, method="zoh")
    f_hz = np.array([float(r["f_hz"]) for r in rows])
    p = np.array([float(r["re"]) + 1j * float(r["im"]) for r in rows])
    keep = f_hz <= 250.0
    want = exact(np.exp(1j * 2 * np.pi * f_hz[keep] * dt))
    db = 20 * np.log10(np.abs(p[keep]) / np.abs(want))
    deg = np.degrees(np.angle(p[keep] / want))
    assert np.max(np.abs(db)) < 0.1 and np.max(np.abs(deg)) < 1.0, (np.max(np.abs(db)), np.max(np.abs(deg)))
    coherence = np.array([float(r["coherence"]) for r in rows])
    assert coherence.min() > 0.999


@pytest.mark.parametrize("kind", ["me2", "cs2", "me3"])
def test_the_flexible_mode_of_a_foreign_plant_shows_at_its_frequency(wafer_bin, tmp_path, kind):
    archive = fp.build("StiffStage", kind, tmp_path / "fmu")
    printed = run(wafer_bin, "--plant", archive, *fp.map_args("StiffStage"), "--response", "measured",
                  "--out", tmp_path / "out")
    modes = [v for (loop, name), v in figures(tmp_path / "out").items() if name == "mode_frequency"]
    assert any(abs(f - 1500.0) < 0.01 * 1500.0 for f in modes), (modes, printed)
    for name in ("bode.png", "nyquist.png", "report.html", "analysis.md", "measured.csv"):
        assert (tmp_path / "out" / name).is_file(), name


def sampled_response(out, f_hz, dt=1e-3):
    """The ZOH equivalent at ``dt`` of the [plant] A, B, C, D an analysis wrote, at ``f_hz``."""
    m = tomllib.loads((out / "transfer_functions.toml").read_text())["plant"]
    ss = control.ss(np.array(m["a"]), np.array(m["b"]).reshape(-1, 1), np.array(m["c"]).reshape(1, -1), m["d"])
    pd = control.c2d(ss, dt, method="zoh")
    return np.array([complex(np.squeeze(pd(np.exp(1j * 2 * np.pi * f * dt)))) for f in f_hz]), pd


FRICTION_ONLY = {k: v for k, v in LINEAR_PLANT.items() if k != "coulomb_friction"}


@pytest.mark.parametrize("effects, point", [(LINEAR_PLANT, "standstill"), (FRICTION_ONLY, "velocity=0.032")],
                         ids=["effects-off-standstill", "friction-on-scan-velocity"])
def test_the_linearised_response_equals_the_measured_one(wafer_bin, tmp_path, effects, point):
    plant = dist_dir() / "WaferStagePlant.fmu"
    settings = [a for k, v in effects.items() for a in ("--plant-set", f"{k}={v}")]
    common = ["--plant", plant, *settings, "--operating-point", point]
    lin = run(wafer_bin, *common, "--out", tmp_path / "lin")  # the default for this FMU
    assert "linearised by directional derivatives at" in lin, lin
    run(wafer_bin, *common, "--response", "measured", "--out", tmp_path / "meas")
    with open(tmp_path / "meas" / "measured.csv") as f:
        rows = [r for r in csv.DictReader(f) if float(r["step_s"]) == 1e-3 and float(r["f_hz"]) <= 250.0]
    f_hz = np.array([float(r["f_hz"]) for r in rows])
    measured = np.array([float(r["re"]) + 1j * float(r["im"]) for r in rows])
    linear, pd = sampled_response(tmp_path / "lin", f_hz)
    db = 20 * np.log10(np.abs(measured / linear))
    deg = np.degrees(np.angle(measured / linear))
    assert np.max(np.abs(db)) < 0.1 and np.max(np.abs(deg)) < 1.0, (point, np.max(np.abs(db)), np.max(np.abs(deg)))
    # The margins of the linearisation: python-control's on the same A, B, C, D.
    ours = figures(tmp_path / "lin")
    tf = tomllib.loads((tmp_path / "lin" / "transfer_functions.toml").read_text())
    C = control.tf(tf["pid_controller"]["num"], tf["pid_controller"]["den"], 1e-3)
    L = control.tf([1], [1, 0], 1e-3) * C * control.tf(pd)
    gm, pm, sm, w180, wc, wstab = control.stability_margins(L, returnall=True)
    i = int(np.argmin(np.abs(pm)))
    assert ours[("pid", "phase_margin")] == pytest.approx(pm[i], rel=1e-6)
    assert ours[("pid", "crossover_frequency")] == pytest.approx(wc[i] / (2 * np.pi), rel=1e-6)
    j = int(np.argmin(np.abs(np.log(gm))))
    assert ours[("pid", "gain_margin")] == pytest.approx(20 * np.log10(gm[j]), rel=1e-6)


def test_linearised_is_refused_for_a_plant_without_model_exchange(wafer_bin, tmp_path):
    archive = fp.build("StiffStage", "cs2", tmp_path / "fmu")
    p = subprocess.run([str(wafer_bin), "analyze", "--plant", str(archive), *fp.map_args("StiffStage"),
                        "--response", "linearised", "--out", str(tmp_path / "out")], capture_output=True, text=True)
    assert p.returncode != 0, p.stdout
    assert "no Model Exchange interface" in p.stderr and "--response measured" in p.stderr, p.stderr


# StiffStage with its flexible mode at 70 Hz, 3 of its 10 kg behind the spring: near the
# PID's 30 Hz crossover, it takes the margins the nominal model promises.
NEAR_MODE = ["--plant-set", "m_flex_kg=3", "--plant-set", "m_carriage_kg=7", "--plant-set", "f_flex_Hz=70"]
MARGINS = re.compile(r"on the plant [^:]*: PM ([0-9.]+) deg at ([0-9.]+) Hz, Ms ([0-9.]+); "
                     r"on the nominal model: PM ([0-9.]+) deg at ([0-9.]+) Hz, Ms ([0-9.]+)")


def test_tune_keeps_the_floors_on_a_plant_whose_mode_breaks_the_nominal_margins(wafer_bin, tmp_path):
    archive = fp.build("StiffStage", "me2", tmp_path / "fmu")
    plant = ["--plant", str(archive), *fp.map_args("StiffStage"), *NEAR_MODE]
    fmus = dist_dir()
    preset = tmp_path / "tuned.toml"
    p = subprocess.run([str(wafer_bin), "tune", "--controller", "PID", "--fmus", str(fmus), *plant,
                        "--iterations", "5", "--out", str(preset)], capture_output=True, text=True, timeout=900)
    assert p.returncode == 0, p.stdout + p.stderr
    start = re.search(r"start pid_crossover_frequency = 30: margins " + MARGINS.pattern, p.stdout)
    assert start, p.stdout
    pm_plant, _, ms_plant, pm_nominal, _, ms_nominal = map(float, start.groups())
    message = f"paper's PID: PM {pm_plant} deg, Ms {ms_plant} on the plant; PM {pm_nominal} deg, Ms {ms_nominal} nominal"
    assert pm_nominal >= 30 and ms_nominal <= 2, message
    assert pm_plant < 30 and ms_plant > 2, message
    # The start is penalised: a cost of 1 m and more instead of micrometres.
    cost = re.search(r"as set up \(Case 1\) ([0-9.]+) um -> ([0-9.]+) um", p.stdout)
    assert cost and float(cost.group(1)) >= 1e6 > float(cost.group(2)), p.stdout
    result = [m for m in MARGINS.finditer(p.stdout)][-1]
    pm, fc, ms = map(float, result.groups()[:3])
    assert pm >= 30 and ms <= 2, f"tuned PID on the plant: PM {pm} deg, Ms {ms}; {message}"
    # analyze --plant with the tuned preset prints the same margins.
    run(wafer_bin, *plant, "--config", preset, "--out", tmp_path / "an")
    ours = figures(tmp_path / "an")
    assert ours[("pid", "phase_margin")] == pytest.approx(pm, abs=0.006), (ours[("pid", "phase_margin")], pm)
    assert ours[("pid", "crossover_frequency")] == pytest.approx(fc, abs=0.006)
    assert ours[("pid", "sensitivity_peak_ms")] == pytest.approx(ms, abs=6e-4)


def test_the_committed_plant_analysis_is_what_the_readme_command_writes(wafer_bin, tmp_path):
    """``results/analysis_plant/analysis.md`` and the table of docs/analysis.md are those of its
    command on the exported WaferStagePlant.fmu."""
    from conftest import REPO

    printed = run(wafer_bin, "--plant", dist_dir() / "WaferStagePlant.fmu", "--response", "measured", "--out", tmp_path)
    table = (tmp_path / "analysis.md").read_text()
    assert table == (REPO / "results" / "analysis_plant" / "analysis.md").read_text(), (
        "results/analysis_plant/analysis.md differs from what the analyze --plant of docs/analysis.md writes: rerun it and commit")
    page = (REPO / "docs" / "analysis.md").read_text()
    assert "wafer-fmu analyze --plant dist/WaferStagePlant.fmu --response measured --out results/analysis_plant" in page
    assert table in page and printed.startswith(table), "docs/analysis.md shows the table of another run"
