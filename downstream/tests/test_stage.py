"""Our stage in the wafer-stage loop: the tracking we sign off on.

Limits in micrometres, on the RMS tracking error over the whole scan (6.8 s). The loop
runs in the native master with the package's trajectory and controller and our plant.
"""

import pytest

#: The RMS error [um] each algorithm must keep with our plant, in Case 2 (floor vibration).
RMS_LIMIT_UM = {"PID": 13.0, "SMC": 1.0, "FOSTA": 1.0, "ANN_FSA": 1.0}
#: The peak error [um] ANN-FSA may reach anywhere in the scan.
PEAK_LIMIT_UM = 3.0
#: Our amplifier's current limit [A].
CURRENT_LIMIT_A = 1.0
#: The RMS of the stage's own error [um] (x_mm - reference, not the encoder's reading) in Case 2.
TRUE_RMS_LIMIT_UM = 1.0
#: The RMS error [um] ANN-FSA must keep in Case 1 with a stage from 9 kg to 12 kg.
MASS_RANGE_RMS_LIMIT_UM = 1.5


def test_ann_fsa_keeps_the_rms_below_its_limit_in_case_2(closed_loop_runner):
    closed_loop_runner("ANN_FSA", case=2).assert_rms_below(RMS_LIMIT_UM["ANN_FSA"])


@pytest.mark.parametrize("algorithm", sorted(RMS_LIMIT_UM))
def test_every_algorithm_tracks_our_stage_in_case_2(closed_loop_runner, algorithm):
    closed_loop_runner(algorithm, case=2).assert_rms_below(RMS_LIMIT_UM[algorithm])


def test_ann_fsa_peak_stays_below_its_limit(closed_loop_runner):
    closed_loop_runner("ANN_FSA", case=2).assert_peak_below(PEAK_LIMIT_UM)


#: What the floor's vibration may add to ANN-FSA's RMS error [um].
VIBRATION_COST_UM = 0.1


def test_the_floor_vibration_costs_ann_fsa_little(closed_loop_runner):
    c1 = closed_loop_runner("ANN_FSA", case=1).rms_um
    c2 = closed_loop_runner("ANN_FSA", case=2).rms_um
    assert c2 - c1 <= VIBRATION_COST_UM, \
        f"the floor vibration adds {c2 - c1:.3f} um RMS ({c1:.3f} -> {c2:.3f} um), over {VIBRATION_COST_UM} um allowed"


def test_ann_fsa_tracks_better_than_pid(closed_loop_runner):
    ann, pid = closed_loop_runner("ANN_FSA", case=2), closed_loop_runner("PID", case=2)
    assert ann.rms_um < pid.rms_um, f"ANN-FSA {ann.rms_um:.2f} um is not below PID {pid.rms_um:.2f} um"


def test_the_current_stays_within_our_amplifier(closed_loop_runner):
    closed_loop_runner("ANN_FSA", case=2).assert_current_below(CURRENT_LIMIT_A)


def test_the_largest_error_is_in_an_acceleration_or_deceleration_phase(closed_loop_runner):
    f = closed_loop_runner("ANN_FSA", case=2).figures
    assert f.peak_phase in ("acceleration phase", "deceleration phase"), f.describe()


def test_the_stage_itself_tracks_as_its_encoder_says(closed_loop_runner):
    """The true error (our x_mm) beside the measured one (x_meas_mm, 1 nm resolution)."""
    run = closed_loop_runner("ANN_FSA", case=2)
    run.assert_rms_below(TRUE_RMS_LIMIT_UM, error="true")
    assert abs(run.true_rms_um - run.rms_um) < 1e-3, run


def test_a_heavier_or_lighter_stage_still_tracks(wafer_loop, wafer_assert):
    """Several masses on the session's loaded loop: the archives are unpacked once."""
    for m_kg in (9.0, 12.0):
        trace = wafer_loop.run({"controller.algorithm": "ANN_FSA", "plant.m_kg": m_kg})
        wafer_assert.assert_rms_below(trace, MASS_RANGE_RMS_LIMIT_UM)
