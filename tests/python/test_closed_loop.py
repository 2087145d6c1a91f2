"""The closed loop: the hand-written fmpy Jacobi master (conftest.jacobi_loop) against the
native master (`wafer-fmu simulate`), and a variable communication step.

Agreement criterion, fmpy vs native: bit for bit, every column. Both masters follow the
same scheme through the same binary, so every value is the same double.
"""

import numpy as np
import pytest
from conftest import ALGORITHMS, COLUMNS, rms

SEED = 3
SHORT = 1.0  # s: dwell, the first acceleration and the start of the constant velocity


def settings(algorithm):
    return {"controller": {"algorithm": algorithm}, "plant": {"noise_seed": SEED}}


def assert_same_trace(fmpy_trace, native):
    for col in COLUMNS:
        same = fmpy_trace[col] == native[col]
        if not same.all():
            k = int(np.argmin(same))
            raise AssertionError(f"{col}: fmpy {fmpy_trace[col][k]!r} vs native {native[col][k]!r} "
                                 f"at t = {native['time'][k]} s ({int((~same).sum())} values differ)")


def assert_plausible(trace, n_expected):
    assert len(trace["time"]) == n_expected
    for col in COLUMNS:
        assert np.all(np.isfinite(trace[col])), col
    assert np.array_equal(trace["error"], trace["measured"] - trace["reference"])
    assert trace["current"][0] == 0.0  # the controller's first output is due at t = T
    assert np.max(np.abs(trace["current"])) > 0
    assert rms(trace["error"]) < 1e-4, "the loop does not track"


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_fmpy_master_equals_native_master_short_scan(algorithm, loop, run_native):
    s = settings(algorithm)
    native = run_native(s, stop=SHORT)
    ours = loop(controller=s["controller"], plant=s["plant"], stop=SHORT)
    assert_plausible(native, 1001)
    assert_same_trace(ours, native)


def test_fmpy_master_equals_native_master_full_scan(loop, run_native):
    s = settings("PID")
    native = run_native(s)  # stop: the trajectory's duration
    ours = loop(controller=s["controller"], plant=s["plant"])
    assert_plausible(native, 6797)
    assert native["time"][-1] == pytest.approx(6.796, abs=1e-12)
    assert native["reference"][-1] == 0.0 and np.max(native["reference"]) == 0.04
    assert_same_trace(ours, native)


# docs/model.md §6.3: RMS / peak error of the full scan with the defaults and one seed, um.
PROTOTYPE = {"PID": (11.82, 47.4), "SMC": (4.70, 7.5), "FOSTA": (1.89, 3.7), "ANN_FSA": (1.82, 3.9)}
# Relative windows on the peak, from the rounding of the stated figure and the peak's spread
# over the noise seeds (measured over seeds 1-10): PID, SMC and FOSTA move by <= 7 nm, so
# the window is the rounding of the stated figure (SMC's 7.5 stands for 7.447: 0.7 %);
# ANN-FSA's peak moves from 3.75 to 4.00 um (std 0.11 um; seed 3: 3.754, -3.8 %): 5 %.
PEAK_WINDOW = {"PID": 0.01, "SMC": 0.01, "FOSTA": 0.01, "ANN_FSA": 0.05}


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_full_scan_matches_the_spec_prototype(algorithm, run_native):
    """RMS within 1 % of the figures of docs/model.md §6.3: they are given to 3 or 4 digits
    (rounding <= 0.3 %) and the 1 nm noise moves them by a few nm from seed to seed (std
    <= 3 nm over seeds 1-10, <= 0.2 %); measured with seed 3: <= 0.3 % off. The peak within
    PEAK_WINDOW."""
    native = run_native(settings(algorithm))
    e = native["error"] * 1e6
    want_rms, want_peak = PROTOTYPE[algorithm]
    assert rms(e) == pytest.approx(want_rms, rel=0.01)
    assert np.max(np.abs(e)) == pytest.approx(want_peak, rel=PEAK_WINDOW[algorithm])


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_half_millisecond_step_gives_the_same_loop(algorithm, loop, run_native):
    """h = 0.5 ms against h = 1 ms. The controller samples at 1 kHz with the inputs of the
    sample instant and holds its output; the plant integrates on the same 0.1 ms substep
    grid; the noise depends on the sensor sample only. So at the common 1 ms points the
    loops agree to rounding (measured over 2 s, every algorithm: identical RMS, current and
    sensor readings; tolerance 1e-12, rounding level). Between the points the sensor holds
    the sample of the latest 1 ms instant (docs/model.md §2.3), so the error at
    t = k T + T/2 is that reading against the reference there."""
    s = settings(algorithm)
    stop = 2.0
    coarse = loop(controller=s["controller"], plant=s["plant"], stop=stop)
    fine = loop(controller=s["controller"], plant=s["plant"], stop=stop, step=5e-4)
    assert len(fine["time"]) == 2 * len(coarse["time"]) - 1
    common = {k: v[::2] for k, v in fine.items()}
    assert np.allclose(common["time"], coarse["time"], rtol=0, atol=1e-12)
    r_coarse, r_common = rms(coarse["error"]), rms(common["error"])
    assert abs(r_common / r_coarse - 1) <= 1e-12, f"RMS at the common points: {r_common} vs {r_coarse}"
    assert np.array_equal(fine["measured"][1::2], fine["measured"][0:-1:2]), "the reading is held between samples"
    assert np.array_equal(fine["error"][1::2], fine["measured"][1::2] - fine["reference"][1::2])
    scale = np.max(np.abs(coarse["current"]))
    assert np.max(np.abs(common["current"] - coarse["current"])) <= 1e-12 * scale
    assert np.array_equal(common["measured"], coarse["measured"]), "the same sensor readings at the common points"
    # Between samples the controller output is held: at t = k T + T/2 it is the one of k T.
    assert np.array_equal(fine["current"][1::2], fine["current"][0:-1:2])
    # The native master with the same step gives the same trace.
    native_fine = run_native(s, step=5e-4, stop=stop)
    assert_same_trace(fine, native_fine)
