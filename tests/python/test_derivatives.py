"""WaferStagePlant's directional derivatives through fmpy (FMI 2.0 `FMU2Model` and FMI 3.0
`FMU3Model`, Model Exchange): A, B, C, D built from `getDirectionalDerivative` equal the
closed form of the nominal model (friction, ripple, cogging, cable and disturbance off) to
1e-12 relative, and, with every effect on, central differences of the FMU's derivatives and
outputs taken through fmpy (steps 1e-6 of each variable's scale: truncation and rounding
errors below 1e-7 of a row's largest entry; tolerance 1e-6 of it). FMI 3.0's adjoint
derivative is the transpose."""

from ctypes import c_double
import zipfile
from xml.etree import ElementTree

import fmpy
from fmpy import extract
from fmpy.fmi2 import FMU2Model
from fmpy.fmi3 import FMU3Model
import numpy as np
import pytest

STATES = ["position", "velocity"]
INPUTS = ["current", "external_force"]
OUTPUTS = ["position_measured", "position", "velocity", "applied_current"]
M, KE, KV = 10.0, 33.2554, 14.196
NOMINAL = {"coulomb_friction": 0.0, "cogging_force": 0.0, "ripple_factor": 0.0, "cable_force": 0.0, "cable_stiffness": 0.0}
DISTURBED = {"disturbance_amplitude": 0.03, "disturbance_frequency": 1.3}


class Plant:
    """An instance in Continuous-Time Mode with the start values given."""

    def __init__(self, path, version, start):
        md = fmpy.read_model_description(path)
        self.version = version
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        cls = FMU2Model if version == "2.0" else FMU3Model
        token = md.guid
        self.fmu = cls(guid=token, unzipDirectory=extract(path), modelIdentifier="WaferStagePlant", instanceName="plant")
        self.fmu.instantiate()
        refs = [self.vr[k] for k in start]
        if version == "2.0":
            self.fmu.setReal(refs, list(start.values()))
            self.fmu.setupExperiment(startTime=0.0)
            self.fmu.enterInitializationMode()
            self.fmu.exitInitializationMode()
            self.fmu.newDiscreteStates()
        else:
            self.fmu.setFloat64(refs, list(start.values()))
            self.fmu.enterInitializationMode(startTime=0.0)
            self.fmu.exitInitializationMode()
            self.fmu.updateDiscreteStates()
        self.fmu.enterContinuousTimeMode()

    def refs(self, names):
        return [self.vr[n] for n in names]

    def at(self, t, x, u):
        self.fmu.setTime(t)
        if self.version == "2.0":
            self.fmu.setReal(self.refs(INPUTS), list(u))
        else:
            self.fmu.setFloat64(self.refs(INPUTS), list(u))
        self.fmu.setContinuousStates((c_double * 2)(*x), 2)

    def evaluate(self, t, x, u):
        """[der(position), der(velocity), outputs...] at (t, x, u)."""
        self.at(t, x, u)
        dx = (c_double * 2)()
        if self.version == "2.0":
            self.fmu.getDerivatives(dx, 2)
            y = self.fmu.getReal(self.refs(OUTPUTS))
        else:
            self.fmu.getContinuousStateDerivatives(dx, 2)
            y = self.fmu.getFloat64(self.refs(OUTPUTS))
        return np.array(list(dx) + list(y))

    def jacobian(self):
        """Columns d[x'; y] / d[x; u] from unit seeds."""
        unknowns = self.refs(["velocity", "acceleration"] + OUTPUTS)
        knowns = self.refs(STATES + INPUTS)
        cols = []
        for j in range(len(knowns)):
            seed = [0.0] * len(knowns)
            seed[j] = 1.0
            cols.append(self.fmu.getDirectionalDerivative(unknowns, knowns, seed))
        return np.array(cols).T, unknowns, knowns

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


@pytest.fixture(params=["2.0", "3.0"])
def plant(request, fmus, fmus3):
    return str((fmus if request.param == "2.0" else fmus3)["WaferStagePlant"]), request.param


def test_the_description_declares_the_derivatives(plant):
    # Read from the XML: fmpy 0.3 maps FMI 3.0's providesDirectionalDerivatives to no field.
    path, version = plant
    with zipfile.ZipFile(path) as z:
        root = ElementTree.fromstring(z.read("modelDescription.xml"))
    names = ["providesDirectionalDerivative"] if version == "2.0" else ["providesDirectionalDerivatives", "providesAdjointDerivatives"]
    for interface in ("ModelExchange", "CoSimulation"):
        element = root.find(interface)
        assert [element.get(n) for n in names] == ["true"] * len(names), interface


def test_nominal_model_gives_the_closed_form(plant):
    path, version = plant
    p = Plant(path, version, NOMINAL)
    try:
        p.at(0.3, [0.013, -0.02], [0.7, 0.1])
        j, _, _ = p.jacobian()
        a, b, c, d = j[:2, :2], j[:2, 2:], j[2:, :2], j[2:, 2:]
        want = {
            "A": np.array([[0.0, 1.0], [0.0, -KV / M]]),
            "B": np.array([[0.0, 0.0], [KE / M, 1.0 / M]]),
            "C": np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [0.0, 0.0]]),
            "D": np.array([[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [1.0, 0.0]]),
        }
        for name, got in zip("ABCD", (a, b, c, d)):
            np.testing.assert_allclose(got, want[name], rtol=1e-12, atol=0.0, err_msg=name)
    finally:
        p.close()


def test_directional_derivatives_match_central_differences(plant):
    path, version = plant
    p = Plant(path, version, DISTURBED)
    rng = np.random.default_rng(11)
    try:
        for n in range(60):
            x = [0.12 * rng.uniform(-0.5, 0.5), [1e-4, 1e-3, 0.1][n % 3] * rng.uniform(-1, 1)]
            u = [rng.uniform(-2.9, 2.9), rng.uniform(-1, 1)]
            t = 1.0 + rng.uniform(-0.5, 0.5)
            p.at(t, x, u)
            j, unknowns, knowns = p.jacobian()
            steps = [1e-6 * 0.024, 1e-6 * max(abs(x[1]), 1e-4), 1e-6, 1e-6]
            fd = np.zeros_like(j)
            for k, h in enumerate(steps):
                z = np.array(x + u)
                zp, zm = z.copy(), z.copy()
                zp[k] += h
                zm[k] -= h
                fd[:, k] = (p.evaluate(t, zp[:2], zp[2:]) - p.evaluate(t, zm[:2], zm[2:])) / (2 * h)
            for i in range(j.shape[0]):
                scale = max(np.max(np.abs(j[i])), np.max(np.abs(fd[i])))
                assert np.max(np.abs(j[i] - fd[i])) <= 1e-6 * scale, (i, j[i], fd[i])
            if version == "3.0":
                p.at(t, x, u)
                for i in range(len(unknowns)):
                    seed = [0.0] * len(unknowns)
                    seed[i] = 1.0
                    row = p.fmu.getAdjointDerivative(unknowns, knowns, seed, nSensitivity=len(knowns))
                    assert list(row) == list(j[i]), (i, row, j[i])
    finally:
        p.close()
