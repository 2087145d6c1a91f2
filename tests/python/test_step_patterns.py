"""The controller at any communication step, through fmpy (docs/model.md §4.1).

With constant inputs the command of sample k does not depend on the master's steps, so one
run with h = T gives the exact sequence; at every communication point t of any step
pattern the outputs must be those of the latest sample k with (k + 1) T <= t (the start
values before the first is due). Four patterns and all four algorithms, driven with fmpy's
FMU2Slave as a system simulator would.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import ALGORITHMS, Slave

T = 1e-3
SAMPLES = 40
INPUTS = {"position_measured": 2e-6, "reference_position": 0.0, "reference_velocity": 0.01,
          "reference_acceleration": 0.0}
OUTPUTS = ("current", "tracking_error", "sliding_variable", "u_eq", "u_st", "u_nn", "nn_estimate")


def started(fmus, algorithm):
    s = Slave.open(fmus["WaferStageController"], f"controller-{algorithm}")
    s.set("algorithm", algorithm)
    s.initialize(stop_time=1.0)
    s.set_all(INPUTS)
    return s


def read(s):
    return np.array(s.fmu.getReal([s.vr(n) for n in OUTPUTS]))


def oracle(fmus, algorithm):
    s = started(fmus, algorithm)
    try:
        seq = [read(s)]
        for k in range(SAMPLES):
            s.fmu.doStep(currentCommunicationPoint=k * T, communicationStepSize=T)
            seq.append(read(s))
    finally:
        s.close()
    return seq


def patterns():
    rng = np.random.default_rng(11)
    mix = list(rng.uniform(0.05, 3.5, 200) * T)
    return {
        "h = 1.5 T": [1.5 * T] * 100,
        "h = 0.4 T (straddling)": [0.4 * T] * 200,
        "0.3 T, then h = T": [0.3 * T] + [T] * 100,
        "random mix": mix,
    }


@pytest.mark.parametrize("algorithm", ALGORITHMS)
@pytest.mark.parametrize("pattern", list(patterns()))
def test_outputs_follow_the_rule_at_every_point(fmus, algorithm, pattern):
    seq = oracle(fmus, algorithm)
    s = started(fmus, algorithm)
    try:
        assert np.array_equal(read(s), seq[0])
        t, points = 0.0, 0
        for h in patterns()[pattern]:
            if t + h > (SAMPLES - 0.5) * T:
                break
            s.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
            t += h
            k = math.floor(t / T + 1e-6)  # seq[k]: the command of sample k - 1, due at k T
            assert np.array_equal(read(s), seq[k]), f"{algorithm}, {pattern}: at t = {t}, expected sample {k - 1}"
            points += 1
        assert points >= 10
    finally:
        s.close()
