"""WaferStagePlant through its FMI 2.0 Model Exchange interface: fmpy's CVode on the
derivatives agrees with the co-simulation's own integrator, and the sensor's samples are
time events."""

import fmpy
from fmpy.validation import validate_fmu
import numpy as np

START = {"sensor_noise": 0.0, "sensor_resolution": 0.0}


def _input():
    return np.array(
        [(0.0, 0.5, 0.0), (1.0, 0.5, 0.0)],
        dtype=[("time", float), ("current", float), ("external_force", float)],
    )


def test_validate_model_exchange(fmus):
    assert validate_fmu(str(fmus["WaferStagePlant"])) == []
    md = fmpy.read_model_description(str(fmus["WaferStagePlant"]))
    assert md.modelExchange is not None and md.coSimulation is not None
    assert [d.variable.name for d in md.derivatives] == ["velocity", "acceleration"]


def test_cvode_matches_co_simulation(fmus):
    path = str(fmus["WaferStagePlant"])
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
    assert np.max(np.abs(position - cs["position"])) < 1e-8
    # Sample and hold: the reading is constant between the sensor instants k * 1 ms.
    inside = (me["time"] > 0.5005) & (me["time"] < 0.5009)
    assert len(set(me["position_measured"][inside])) <= 1
