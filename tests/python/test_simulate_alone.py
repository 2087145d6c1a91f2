"""Each FMU alone through fmpy.simulate_fmu (Co-Simulation: output_interval is the
communication step), against closed-form values from docs/model.md."""

import math

import numpy as np
import pytest
from conftest import LINEAR_PLANT, Slave
from fmpy import simulate_fmu

# --------------------------------------------------------------------------------------
# ScanTrajectory (docs/model.md §3): L = 0.04, V = 0.032, A = 0.5, J = 50, dwell 0.3, 2 cycles
# --------------------------------------------------------------------------------------
L, V, A, J, DWELL = 0.04, 0.032, 0.5, 50.0, 0.3
TJ = A / J  # 10 ms
TA = V / A - TJ  # 54 ms
TACC = 2 * TJ + TA
DACC = V * TACC / 2  # 1.184 mm
TV = (L - 2 * DACC) / V  # 1.176 s
TM = 2 * TACC + TV  # 1.324 s
DURATION = 2 * (2 * DWELL + 2 * TM) + DWELL  # 6.796 s


def first_move(tau):
    """Closed-form r(t), r'(t) of the first move, tau = t - DWELL in [0, TM]."""
    if tau <= TJ:
        return J * tau**3 / 6, J * tau**2 / 2
    if tau <= TJ + TA:
        d = tau - TJ
        p1, v1 = J * TJ**3 / 6, J * TJ**2 / 2
        return p1 + v1 * d + A * d**2 / 2, v1 + A * d
    if tau <= TACC:
        d = TACC - tau
        return DACC - V * d + J * d**3 / 6, V - J * d**2 / 2
    if tau <= TACC + TV:
        return DACC + V * (tau - TACC), V
    p, v = first_move(TM - tau)
    return L - p, v


def simulate_trajectory(fmus, h, stop=DURATION):
    return simulate_fmu(
        str(fmus["ScanTrajectory"]), stop_time=stop, output_interval=h,
        output=["position", "velocity", "acceleration", "jerk"],
    )


def test_trajectory_calculated_parameters(fmus):
    s = Slave.open(fmus["ScanTrajectory"], "trajectory")
    try:
        s.fmu.setupExperiment(startTime=0.0)
        s.fmu.enterInitializationMode()
        duration, move_time = s.get("duration"), s.get("move_time")
    finally:
        s.fmu.freeInstance()
    assert duration == pytest.approx(6.796, abs=1e-12)
    assert move_time == pytest.approx(1.324, abs=1e-12)
    assert DURATION == pytest.approx(6.796, abs=1e-12) and DACC == pytest.approx(1.184e-3, abs=1e-15)


def test_trajectory_against_closed_form(fmus):
    h = 1e-3
    r = simulate_trajectory(fmus, h)
    t, p, v, a, j = (r[k] for k in ("time", "position", "velocity", "acceleration", "jerk"))
    assert len(t) == round(DURATION / h) + 1
    # Limits reached exactly: peak velocity, acceleration and jerk.
    assert np.max(np.abs(v)) == pytest.approx(V, rel=1e-12)
    assert np.max(np.abs(a)) == pytest.approx(A, rel=1e-12)
    assert np.max(np.abs(j)) == pytest.approx(J, rel=1e-12)
    # Constant velocity phase: exactly V; the dwell after the first move: exactly L, at rest.
    cruise = (t > DWELL + TACC + 1e-6) & (t < DWELL + TACC + TV - 1e-6)
    assert cruise.sum() > 1000 and np.all(v[cruise] == V)
    dwell = (t >= DWELL + TM - 1e-9) & (t < 2 * DWELL + TM - 1e-9)
    assert dwell.sum() == 300
    assert np.all(p[dwell] == L), "the first move must end at exactly L = 0.04"
    assert np.all(v[dwell] == 0.0) and np.all(a[dwell] == 0.0)
    # Back at exactly 0 after the return, and at the end; at rest before the first move.
    back = (t >= 2 * DWELL + 2 * TM - 1e-9) & (t < 3 * DWELL + 2 * TM - 1e-9)
    assert np.all(p[back] == 0.0)
    assert p[-1] == 0.0 and v[-1] == 0.0
    assert np.all(p[t < DWELL - 1e-9] == 0.0)
    # The first move, sample by sample, against the closed form.
    move = (t >= DWELL) & (t <= DWELL + TM)
    expected = np.array([first_move(tau) for tau in t[move] - DWELL])
    np.testing.assert_allclose(p[move], expected[:, 0], rtol=0, atol=1e-14)
    np.testing.assert_allclose(v[move], expected[:, 1], rtol=0, atol=1e-12)
    # The second cycle repeats the first.
    n_cycle = round(2 * (DWELL + TM) / h)
    np.testing.assert_allclose(p[n_cycle:2 * n_cycle], p[:n_cycle], rtol=0, atol=1e-14)
    # The outputs are consistent with each other: v integrates to p (the trapezoid rule's
    # error over an acceleration phase is h^2 A / 12 = 4.17e-8 m, and cancels over a move).
    p_int = np.concatenate([[0.0], np.cumsum((v[1:] + v[:-1]) / 2 * h)])
    assert np.max(np.abs(p_int - p)) < 1.01 * h**2 * A / 12
    assert abs(p_int[-1] - p[-1]) < 1e-12


@pytest.mark.parametrize("h", [1e-3, 2.5e-4, 7e-4])
def test_trajectory_samples_are_exact_for_any_step(fmus, h):
    """Closed form, not integrated: any communication step samples the same profile."""
    stop = DWELL + TACC + 0.05
    r = simulate_trajectory(fmus, h, stop=stop)
    t, p, v = r["time"], r["position"], r["velocity"]
    sel = t >= DWELL
    expected = np.array([first_move(tau) for tau in t[sel] - DWELL])
    np.testing.assert_allclose(p[sel], expected[:, 0], rtol=0, atol=1e-14)
    np.testing.assert_allclose(v[sel], expected[:, 1], rtol=0, atol=1e-12)


# --------------------------------------------------------------------------------------
# WaferStagePlant (docs/model.md §2), linear configuration, constant current
# --------------------------------------------------------------------------------------
M, KE, KV = 10.0, 33.2554, 14.196


def linear_response(i, t):
    """M p'' = Ke i - Kv p' from rest: v = Ke i/Kv (1 - e^{-a t}), p = Ke i/Kv (t - (1 - e^{-a t})/a)."""
    a = KV / M
    vinf = KE * i / KV
    one_minus_exp = -np.expm1(-a * t)
    return vinf * (t - one_minus_exp / a), vinf * one_minus_exp


def constant_input(name, value, stop):
    return np.array([(0.0, value), (stop, value)], dtype=[("time", np.float64), (name, np.float64)])


@pytest.mark.parametrize("h", [1e-3, 2.5e-4, 3.7e-3])
def test_linear_plant_against_closed_form(fmus, h):
    i, stop = 0.7, 2.0
    r = simulate_fmu(
        str(fmus["WaferStagePlant"]), stop_time=stop, output_interval=h, start_values=LINEAR_PLANT,
        input=constant_input("current", i, stop),
        output=["position", "velocity", "position_measured", "applied_current"],
    )
    t = r["time"]
    assert t[-1] == pytest.approx(stop)
    p, v = linear_response(i, t)
    assert p[-1] > 1.0  # 1.64 m/s terminal velocity: the stage moves by metres
    nz = t > 0
    assert np.max(np.abs(r["position"][nz] / p[nz] - 1)) < 1e-9
    assert np.max(np.abs(r["velocity"][nz] / v[nz] - 1)) < 1e-9
    assert r["position"][0] == 0.0 and r["velocity"][0] == 0.0
    # No noise, no quantisation: the reading is the true position of the latest sensor
    # sample t_k = k 1 ms <= t, held until the next (docs/model.md §2.3).
    tk = np.floor(t / 1e-3 + 1e-6) * 1e-3
    on = np.abs(t - tk) <= 1e-9
    assert np.array_equal(r["position_measured"][on], r["position"][on])
    pk, _ = linear_response(i, tk)
    nzk = tk > 0
    assert np.max(np.abs(r["position_measured"][nzk] / pk[nzk] - 1)) < 1e-9
    assert np.all(r["position_measured"][~nzk] == 0.0)
    assert np.all(r["applied_current"][1:] == i)


def test_plant_saturates_the_current(fmus):
    stop = 0.5
    r = simulate_fmu(
        str(fmus["WaferStagePlant"]), stop_time=stop, output_interval=1e-3,
        start_values={**LINEAR_PLANT, "current_limit": 3.0},
        input=constant_input("current", 10.0, stop), output=["velocity", "applied_current"],
    )
    assert np.all(r["applied_current"][1:] == 3.0)
    _, v = linear_response(3.0, r["time"])
    np.testing.assert_allclose(r["velocity"], v, rtol=1e-9, atol=1e-15)


def plant_noise(fmus, h, seed, stop=0.2):
    r = simulate_fmu(
        str(fmus["WaferStagePlant"]), stop_time=stop, output_interval=h,
        start_values={"noise_seed": seed}, output=["position", "position_measured"],
    )
    return r["time"], r["position_measured"], r["position"]


def test_sensor_noise_depends_on_seed_and_sample_only(fmus):
    """Defaults: 1 nm noise, 1 nm quantisation; the reading of sensor sample k depends on
    (seed, k) only, so a finer communication step sees the same readings at the same times."""
    t1, y1, p1 = plant_noise(fmus, 1e-3, seed=3)
    t2, y2, p2 = plant_noise(fmus, 5e-4, seed=3)
    _, y3, _ = plant_noise(fmus, 1e-3, seed=4)
    assert np.allclose(t2[::2], t1)
    n = y1 - p1
    assert 0.3e-9 < np.std(n) < 3e-9, f"noise std {np.std(n)}"
    assert np.all(np.abs(n) < 7e-9)
    q = np.round(y1 / 1e-9)
    assert np.allclose(y1, q * 1e-9, rtol=0, atol=1e-18), "readings are multiples of 1 nm"
    assert np.array_equal(y2[::2], y1), "the readings must not depend on the communication step"
    assert np.sum(y3 != y1) > len(y1) // 2, "another seed must give other noise"


# --------------------------------------------------------------------------------------
# WaferStageController (docs/model.md §4.4), PID, constant inputs
# --------------------------------------------------------------------------------------
T = 1e-3


def pid_kp_closed_form(fc=30.0, a_bar=-1.092, b_bar=3.9124):
    wc = 2 * math.pi * fc
    wi, wd, wt = wc / 10, wc / 4, 4 * wc
    s = 1j * wc
    shape = (1 + wi / s) * (1 + s / wd) / (1 + s / wt)
    plant = b_bar / (s * s - a_bar * s)
    return 1 / abs(shape * plant)


def simulate_controller(fmus, h, stop=0.01, **inputs):
    return simulate_fmu(
        str(fmus["WaferStageController"]), stop_time=stop, output_interval=h,
        start_values={"algorithm": 1, **inputs}, output=["current", "tracking_error"],
    )


@pytest.mark.parametrize("h", [T, T / 4])
def test_pid_step_response_has_a_one_sample_delay(fmus, h):
    r_step = 1e-4
    r = simulate_controller(fmus, h, reference_position=r_step)
    t, u = r["time"], r["current"]
    assert np.all(np.isfinite(u))
    before = t < T - 1e-12
    assert np.all(u[before] == 0.0), "the output may change only at t = T"
    first = np.argmax(~before)
    assert t[first] == pytest.approx(T)
    assert u[first] > 0, "a positive reference step must give a positive current"
    assert np.max(np.abs(u)) <= 3.0
    # The first command from the Tustin-discretised series PID: u_0 = Kp (1 + w_i T/2) b0 e_0.
    wc = 2 * math.pi * 30.0
    c = 2 / T
    b0 = (1 + c / (wc / 4)) / (1 + c / (4 * wc))
    u0 = pid_kp_closed_form() * (1 + (wc / 10) * T / 2) * b0 * r_step
    assert u[first] == pytest.approx(u0, rel=1e-9)
    # Held between samples: zero-order hold on the 1 kHz grid.
    k = np.floor(t / T + 1e-9).astype(int)
    for kk in range(1, 9):
        assert np.all(u[k == kk] == u[k == kk][0])
    # The tracking error e = p_meas - r of the last sample.
    assert r["tracking_error"][first] == pytest.approx(-r_step, rel=1e-12)


def test_pid_kp_is_the_crossover_design(fmus):
    s = Slave.open(fmus["WaferStageController"], "controller")
    try:
        s.set("algorithm", "PID")
        s.initialize(1.0)
        kp = s.get("pid_kp")
    finally:
        s.close()
    assert kp == pytest.approx(pid_kp_closed_form(), rel=1e-12)


@pytest.mark.parametrize("multiple", [2, 10])
def test_pid_steps_longer_than_the_sample_period(fmus, multiple):
    """A doStep of h = m T executes m samples (inputs held at their value at t): with
    constant inputs the outputs at t = n h are those of the h = T run at the same times."""
    stop = 0.05
    ref = simulate_controller(fmus, T, stop=stop, reference_position=1e-4)
    r = simulate_controller(fmus, multiple * T, stop=stop, reference_position=1e-4)
    assert len(r["time"]) == round(stop / (multiple * T)) + 1
    np.testing.assert_allclose(r["time"], ref["time"][::multiple], rtol=0, atol=1e-12)
    assert np.array_equal(r["current"], ref["current"][::multiple])
    assert np.count_nonzero(np.diff(ref["current"])) > stop / T / 2  # the output does evolve
