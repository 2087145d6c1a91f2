"""``wafer-fmu analyze`` on a plant of the user's.

* a linear model (``--linear-model``, a two-mass stage with a flexible mode): margins and
  crossover equal python-control's on the same model (``ss``, ``c2d(..., "zoh")``, the z^-1
  delay and the PID's C(z) from ``transfer_functions.toml``), to 1e-6 relative;
* the response measured through the project's WaferStagePlant with its effects off equals
  the analytic ZOH response of M p'' = Ke i - Kv p' within 0.1 dB and 1 degree up to half
  the Nyquist frequency;
* the foreign C plant StiffStage (never seen by the project's code) shows its 1.5 kHz mode
  within 1 %, through each of its FMU kinds.
"""

from __future__ import annotations

import csv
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
    printed = run(wafer_bin, "--plant", dist_dir() / "WaferStagePlant.fmu", *settings, "--out", tmp_path)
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
    printed = run(wafer_bin, "--plant", archive, *fp.map_args("StiffStage"), "--out", tmp_path / "out")
    modes = [v for (loop, name), v in figures(tmp_path / "out").items() if name == "mode_frequency"]
    assert any(abs(f - 1500.0) < 0.01 * 1500.0 for f in modes), (modes, printed)
    for name in ("bode.png", "nyquist.png", "report.html", "analysis.md", "measured.csv"):
        assert (tmp_path / "out" / name).is_file(), name
