"""WaferStagePlant through its Model Exchange interfaces, FMI 2.0 and FMI 3.0: fmpy's
validator finds no problem, fmpy's CVode on the derivatives agrees with the co-simulation's
own integrator, and the sensor's samples are time events."""

import fmpy
from fmpy.validation import validate_fmu
import numpy as np
import pytest

START = {"sensor_noise": 0.0, "sensor_resolution": 0.0}
# The largest deviation of CVode (relative tolerance 1e-10) from the co-simulation over
# one second, in m.
TOLERANCE = 1e-8


def _input():
    return np.array(
        [(0.0, 0.5, 0.0), (1.0, 0.5, 0.0)],
        dtype=[("time", float), ("current", float), ("external_force", float)],
    )


@pytest.fixture(params=["2.0", "3.0"])
def plant(request, fmus, fmus3):
    return str((fmus if request.param == "2.0" else fmus3)["WaferStagePlant"]), request.param


def test_validate_model_exchange(plant):
    path, version = plant
    assert validate_fmu(path) == []
    md = fmpy.read_model_description(path)
    assert md.fmiVersion == version
    assert md.modelExchange is not None and md.coSimulation is not None
    assert md.modelExchange.modelIdentifier == md.coSimulation.modelIdentifier == "WaferStagePlant"
    assert [d.variable.name for d in md.derivatives] == ["velocity", "acceleration"]
    assert [d.variable.derivative.name for d in md.derivatives] == ["position", "velocity"]
    if version == "3.0":
        # The states and their derivatives are InitialUnknowns (FMI 3.0, section 2.4.8).
        initial = {u.variable.name for u in md.initialUnknowns}
        assert {"position", "velocity", "acceleration"} <= initial
        assert md.eventIndicators == []


def _cvode_against_co_simulation(path):
    common = dict(start_time=0.0, stop_time=1.0, output_interval=1e-3, start_values=START, input=_input())
    cs = fmpy.simulate_fmu(path, fmi_type="CoSimulation", step_size=1e-3, output=["position"], **common)
    me = fmpy.simulate_fmu(
        path,
        fmi_type="ModelExchange",
        solver="CVode",
        relative_tolerance=1e-10,
        output=["position", "position_measured"],
        **common,
    )
    position = np.interp(cs["time"], me["time"], me["position"])
    return cs, me, np.max(np.abs(position - cs["position"]))


def test_cvode_matches_co_simulation(plant):
    path, version = plant
    cs, me, deviation = _cvode_against_co_simulation(path)
    print(f"FMI {version}: CVode against the co-simulation: {deviation:.3e} m")
    # The stage moves: the comparison is not of two zeros.
    assert np.max(np.abs(cs["position"])) > 1e-2
    assert deviation < TOLERANCE
    # Sample and hold: the reading is constant between the sensor instants k * 1 ms, and
    # follows the position at them.
    inside = (me["time"] > 0.5005) & (me["time"] < 0.5009)
    assert len(set(me["position_measured"][inside])) <= 1
    assert np.max(np.abs(me["position_measured"] - me["position"])) < 1e-3


def test_fmi2_and_fmi3_model_exchange_agree(fmus, fmus3):
    """The two interfaces share one instance and one set of equations."""
    _, me2, _ = _cvode_against_co_simulation(str(fmus["WaferStagePlant"]))
    _, me3, _ = _cvode_against_co_simulation(str(fmus3["WaferStagePlant"]))
    position3 = np.interp(me2["time"], me3["time"], me3["position"])
    assert np.max(np.abs(position3 - me2["position"])) < 1e-10


def test_the_reading_is_the_same_held_sample_in_both_interfaces(plant):
    """At a 0.5 ms communication step the co-simulation holds the sample of the latest
    1 ms sensor instant, as Model Exchange does between its time events (docs/model.md
    §2.3): the two readings agree to CVode's error at every point, not only on the grid."""
    path, _ = plant
    common = dict(start_time=0.0, stop_time=0.2, output_interval=5e-4, start_values=START, input=_input())
    out = ["position", "position_measured"]
    cs = fmpy.simulate_fmu(path, fmi_type="CoSimulation", step_size=5e-4, output=out, **common)
    me = fmpy.simulate_fmu(path, fmi_type="ModelExchange", solver="CVode", relative_tolerance=1e-10, output=out, **common)
    # fmpy records an event's time twice (before and after it): the value after it.
    after = [np.flatnonzero(np.abs(me["time"] - t) < 1e-12)[-1] for t in cs["time"]]
    y_me = me["position_measured"][after]
    y, p = cs["position_measured"], cs["position"]
    assert np.array_equal(y[0::2], p[0::2]), "a fresh sample at every 1 ms instant"
    assert np.array_equal(y[1::2], y[0:-1:2]), "held at k ms + 0.5 ms"
    assert np.max(np.abs(p[1::2] - y[1::2])) > 1e-6, "the stage moves between the samples"
    assert np.max(np.abs(y_me - y)) < TOLERANCE
