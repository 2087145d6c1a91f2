"""Our controller with a plant that another tool exported (pythonfmu).

The external plant is the linear stage M p'' = Ke sat(i) - Kv p' (+ F_ext), integrated like
WaferStagePlant: fixed RK4 substeps of 1e-4 s from the instance's own time to t + h, the
last substep shortened (a remainder within 1e-9 of a full substep is taken as one); outputs
position_measured = position (no noise, no quantisation), position, velocity. Closing the
loop trajectory + controller (PID) + that plant with the fmpy Jacobi master must give the
same RMS error as with our WaferStagePlant in its linear configuration with the same
current limit (3 A).
"""

import subprocess
import textwrap

import numpy as np
import pytest
from conftest import ALGORITHMS, LINEAR_PLANT, Slave, jacobi_loop, rms, tool
from fmpy import read_model_description
from fmpy.validation import validate_fmu

PLANT_SOURCE = textwrap.dedent(
    '''
    from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real


    class PythonPlant(Fmi2Slave):
        """Linear wafer stage M p'' = Ke sat(i) - Kv p' + F_ext, RK4 substeps."""

        author = "wafer-fmu test suite"
        description = "External linear stage for the controller tests"

        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            self.mass = 10.0
            self.force_constant = 33.2554
            self.viscous_friction = 14.196
            self.current_limit = 3.0
            self.integrator_step = 1e-4
            self.current = 0.0
            self.external_force = 0.0
            self.position_measured = 0.0
            self.position = 0.0
            self.velocity = 0.0
            self._time = 0.0
            fixed = dict(causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
            out = dict(causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                       initial=Fmi2Initial.exact)
            inp = dict(causality=Fmi2Causality.input, variability=Fmi2Variability.continuous)
            for name in ("mass", "force_constant", "viscous_friction", "current_limit",
                         "integrator_step"):
                self.register_variable(Real(name, **fixed))
            self.register_variable(Real("current", **inp))
            self.register_variable(Real("external_force", **inp))
            for name in ("position_measured", "position", "velocity"):
                self.register_variable(Real(name, **out))

        def setup_experiment(self, start_time, stop_time, tolerance):
            self._time = start_time

        def _accel(self, v, i):
            return (self.force_constant * i - self.viscous_friction * v + self.external_force) / self.mass

        def do_step(self, current_time, step_size):
            i = min(max(self.current, -self.current_limit), self.current_limit)
            hs = self.integrator_step
            t, t_end = self._time, current_time + step_size
            p, v = self.position, self.velocity
            while t < t_end:
                remaining = t_end - t
                h = remaining if remaining <= hs * (1.0 + 1e-9) else hs
                k1p, k1v = v, self._accel(v, i)
                k2p, k2v = v + k1v * (h / 2.0), self._accel(v + k1v * (h / 2.0), i)
                k3p, k3v = v + k2v * (h / 2.0), self._accel(v + k2v * (h / 2.0), i)
                k4p, k4v = v + k3v * h, self._accel(v + k3v * h, i)
                p = p + (k1p + k2p * 2.0 + k3p * 2.0 + k4p) * (h / 6.0)
                v = v + (k1v + k2v * 2.0 + k3v * 2.0 + k4v) * (h / 6.0)
                t = t_end if h == remaining else t + h
            self._time = t_end
            self.position, self.velocity = p, v
            self.position_measured = p
            return True
    '''
)

# WaferStagePlant configured like the external plant: linear, saturation at 3 A.
# The same scheme as the external plant: fixed RK4 substeps of 1e-4 s.
OUR_LINEAR_PLANT = {**LINEAR_PLANT, "current_limit": 3.0, "integrator": "RK4"}
STOP = None  # the full scan (the trajectory's duration, 6.796 s)


@pytest.fixture(scope="module")
def python_plant(tmp_path_factory):
    d = tmp_path_factory.mktemp("pythonfmu")
    (d / "plant.py").write_text(PLANT_SOURCE)
    out = d / "out"
    p = subprocess.run(
        [tool("pythonfmu"), "build", "-f", "plant.py", "-d", str(out), "--no-external-tool"],
        cwd=d, capture_output=True, text=True, timeout=120,
    )
    assert p.returncode == 0, f"pythonfmu build failed:\n{p.stdout}\n{p.stderr}"
    fmu = out / "PythonPlant.fmu"
    assert fmu.is_file(), f"pythonfmu wrote no {fmu}: {sorted(out.iterdir())}"
    return fmu


def test_the_external_plant_is_a_valid_fmu(python_plant):
    assert validate_fmu(str(python_plant)) == []
    md = read_model_description(str(python_plant))
    names = {v.name for v in md.modelVariables}
    assert {"current", "external_force", "position_measured", "position", "velocity"} <= names


def test_external_plant_matches_our_linear_plant_open_loop(python_plant, fmus):
    """Same RK4 scheme: a constant current through both plants, to rounding."""
    results = []
    for path, params in ((python_plant, {}), (fmus["WaferStagePlant"], OUR_LINEAR_PLANT)):
        s = Slave.open(path, "plant")
        try:
            s.set_all(params)
            s.initialize(0.5)
            s.fmu.setReal([s.vr("current")], [0.7])
            traj = []
            for n in range(500):
                s.fmu.doStep(currentCommunicationPoint=n * 1e-3, communicationStepSize=1e-3)
                traj.append((s.get("position"), s.get("velocity")))
        finally:
            s.close()
        results.append(np.array(traj))
    ext, ours = results
    assert ours[-1, 0] > 0.01  # the stage did move
    np.testing.assert_allclose(ext, ours, rtol=1e-12, atol=1e-18)


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_closed_loop_with_external_plant_matches_ours(python_plant, fmus, algorithm):
    ctrl = {"algorithm": algorithm}
    ext = jacobi_loop(fmus, controller=ctrl, plant_fmu=python_plant, stop=STOP)
    ours = jacobi_loop(fmus, controller=ctrl, plant=OUR_LINEAR_PLANT, stop=STOP)
    e_ext, e_ours = rms(ext["error"]), rms(ours["error"])
    assert 1e-7 < e_ours < 1e-3, f"implausible RMS error {e_ours} m"
    assert abs(e_ext - e_ours) <= 1e-9 * e_ours, f"RMS {e_ext} (pythonfmu) vs {e_ours} (ours)"
    # The whole trace, not only its RMS.
    np.testing.assert_allclose(ext["position"], ours["position"], rtol=0, atol=1e-9 * np.max(np.abs(ours["position"])))
    np.testing.assert_allclose(ext["current"], ours["current"], rtol=0, atol=1e-9 * np.max(np.abs(ours["current"])))
