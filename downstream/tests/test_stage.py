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
