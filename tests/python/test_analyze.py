"""``wafer-fmu analyze`` against python-control on the same linear model.

The analysis writes the loop's transfer functions (``transfer_functions.toml``) beside its
figures (``analysis.csv``). python-control builds the same discrete-time systems from those
coefficients and computes every crossing with its polynomial method
(``stability_margins(returnall=True)``); the figures agree to 1e-6 relative (measured: about
1e-12). The open loop is checked to be z^-1 C(z) P_d(z), and P_d the zero-order-hold
equivalent of the nominal model, through python-control's own ``c2d``.
"""

from __future__ import annotations

import csv
import subprocess
import tomllib

import control
import numpy as np
import pytest
from scipy.optimize import minimize_scalar

CASES = [
    {},  # the defaults: 30 Hz design crossover, the nominal model
    {"pid_crossover_frequency": 60.0},
    {"pid_crossover_frequency": 100.0},
    {"pid_crossover_frequency": 15.0, "A_nominal": -3.0, "B_nominal": 2.5},
]


def analyze(wafer_bin, out, settings):
    cmd = [str(wafer_bin), "analyze", "--out", str(out)]
    for k, v in settings.items():
        cmd += ["--set", f"controller.{k}={v}"]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    tf = tomllib.loads((out / "transfer_functions.toml").read_text())
    with open(out / "analysis.csv") as f:
        figures = {r["name"]: float(r["value"]) if r["value"] else None for r in csv.DictReader(f)}
    dt = tf["sample_period"]
    sys = {k: control.tf(tf[k]["num"], tf[k]["den"], dt) for k in ("controller", "plant", "open_loop")}
    return p.stdout, figures, sys, dt


@pytest.mark.parametrize("settings", CASES, ids=[str(c) or "defaults" for c in CASES])
def test_margins_and_crossovers_equal_python_control(wafer_bin, tmp_path, settings):
    printed, ours, sys, dt = analyze(wafer_bin, tmp_path, settings)
    L = sys["open_loop"]
    gm, pm, sm, w180, wc, wstab = control.stability_margins(L, returnall=True, method="poly")
    assert len(wc) >= 1
    # The reported phase margin: python-control's choice, the one smallest in magnitude.
    i = int(np.argmin(np.abs(pm)))
    assert ours["phase_margin"] == pytest.approx(pm[i], rel=1e-6)
    assert ours["crossover_frequency"] == pytest.approx(wc[i] / (2 * np.pi), rel=1e-6)
    # The reported gain margin: the one whose |log GM| is smallest.
    j = int(np.argmin(np.abs(np.log(gm))))
    assert ours["gain_margin"] == pytest.approx(20 * np.log10(gm[j]), rel=1e-6)
    assert ours["phase_crossover_frequency"] == pytest.approx(w180[j] / (2 * np.pi), rel=1e-6)
    # Ms = 1 / min |1 + L| over (0, pi/T), from python-control's evaluation of L on a dense
    # grid refined by scipy (its polynomial wstab can miss the minimum or return one above the
    # Nyquist frequency). The location of a smooth minimum is fixed only to about sqrt(eps).
    w = np.logspace(-4, np.log10(np.pi / dt * (1 - 1e-9)), 200_000)
    dist = np.abs(1 + L(np.exp(1j * w * dt)))
    k = int(np.argmin(dist))
    best = minimize_scalar(lambda x: abs(1 + L(np.exp(1j * x * dt))), bounds=(w[k - 1], w[k + 1]),
                           method="bounded", options={"xatol": 1e-12})
    assert ours["sensitivity_peak_ms"] == pytest.approx(1 / best.fun, rel=1e-6)
    assert ours["sensitivity_peak_frequency"] == pytest.approx(best.x / (2 * np.pi), rel=1e-6)
    # The closed-loop bandwidth: |T| = -3 dB there, and above -3 dB everywhere below it.
    T = control.feedback(L, 1)
    w_bw = 2 * np.pi * ours["closed_loop_bandwidth"]
    assert abs(T(np.exp(1j * w_bw * dt))) == pytest.approx(1 / np.sqrt(2), rel=1e-9)
    below = np.linspace(1e-3, w_bw, 2000)[:-1]
    assert np.all(np.abs(T(np.exp(1j * below * dt))) > 1 / np.sqrt(2))
    assert "| phase_margin |" in printed


@pytest.mark.parametrize("settings", CASES[:2], ids=["defaults", "60 Hz"])
def test_the_open_loop_is_delay_controller_and_zoh_plant(wafer_bin, tmp_path, settings):
    _, _, sys, dt = analyze(wafer_bin, tmp_path, settings)
    a = settings.get("A_nominal", -1.092)
    b = settings.get("B_nominal", 3.9124)
    zoh = control.c2d(control.tf([b], [1, -a, 0]), dt, method="zoh")
    delay = control.tf([1], [1, 0], dt)
    z = np.exp(1j * 2 * np.pi * np.logspace(-1, np.log10(400), 200) * dt)
    np.testing.assert_allclose(sys["plant"](z), zoh(z), rtol=1e-9)
    np.testing.assert_allclose(sys["open_loop"](z), (delay * sys["controller"] * zoh)(z), rtol=1e-9)


def test_bad_settings_are_refused_with_the_range(wafer_bin, tmp_path):
    for setting, message in [
        ("controller.pid_crossover_frequency=600", "pid_crossover_frequency"),
        ("controller.no_such_gain=1", "no_such_gain"),
    ]:
        p = subprocess.run([str(wafer_bin), "analyze", "--out", str(tmp_path / "x"), "--set", setting],
                           capture_output=True, text=True, timeout=60)
        assert p.returncode != 0 and message in p.stderr, p.stderr
        assert not (tmp_path / "x").exists()


def test_the_committed_analysis_is_what_analyze_writes(wafer_bin, tmp_path):
    """``results/analysis/`` and the table of docs/analysis.md are those of one ``wafer-fmu analyze`` run."""
    from conftest import REPO

    p = subprocess.run([str(wafer_bin), "analyze", "--out", str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    committed = REPO / "results" / "analysis"
    names = sorted(f.name for f in tmp_path.iterdir())
    assert names == sorted(f.name for f in committed.iterdir())
    for name in names:
        assert (tmp_path / name).read_bytes() == (committed / name).read_bytes(), (
            f"results/analysis/{name} differs from what `wafer-fmu analyze` writes: rerun it and commit")
    table = (tmp_path / "analysis.md").read_text()
    assert table in (REPO / "docs" / "analysis.md").read_text(), "docs/analysis.md shows the analysis table of another run"
