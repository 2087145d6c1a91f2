"""A wafer stage as a design team would bring it: exported by another tool (pythonfmu),
with its own names and units.

    m x'' = F - c x' - F_c tanh(x' / v_eps)

Input ``F`` [N] (a force, not a current), outputs ``x_meas_mm`` and ``x_mm`` [mm] and
``v_mm_s`` [mm/s], parameters ``m_kg``, ``c_visc``, ``F_coulomb``, ``v_eps``, ``h_int``, and for the tests of
failing plants ``fail_after`` (doStep fails from this time on, with a logged message) and
``nan_after`` (the outputs become NaN from this time on); both default to never.
Integrated with classical RK4 substeps of ``h_int`` from the instance's own time to the
communication point (the last substep shortened), the force held over the step. The
project's code has never seen this model: the tests connect it through a mapping
(``current=F*33.2554``, ``position_measured=x_meas_mm*0.001``, ``position=x_mm*0.001``).
"""

import math

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Status


class ForeignStage(Fmi2Slave):
    """Linear motor stage with viscous and Coulomb friction; positions in millimetres."""

    author = "design team"
    description = "Stage with a force input and millimetre outputs"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.m_kg = 10.0
        self.c_visc = 14.196
        self.F_coulomb = 0.2
        self.v_eps = 1e-4
        self.h_int = 1e-4
        self.fail_after = 1e9
        self.nan_after = 1e9
        self.steps_taken = 0
        self.F = 0.0
        self.x_meas_mm = 0.0
        self.x_mm = 0.0
        self.v_mm_s = 0.0
        self._t = 0.0
        self._x = 0.0
        self._v = 0.0
        fixed = dict(causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
        out = dict(causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                   initial=Fmi2Initial.exact)
        for name in ("m_kg", "c_visc", "F_coulomb", "v_eps", "h_int", "fail_after", "nan_after"):
            self.register_variable(Real(name, **fixed))
        self.register_variable(Real("F", causality=Fmi2Causality.input, variability=Fmi2Variability.continuous))
        for name in ("x_meas_mm", "x_mm", "v_mm_s"):
            self.register_variable(Real(name, **out))
        self.register_variable(Integer("steps_taken", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete, initial=Fmi2Initial.exact))

    def setup_experiment(self, start_time, stop_time, tolerance):
        self._t = start_time

    def _a(self, v):
        return (self.F - self.c_visc * v - self.F_coulomb * math.tanh(v / self.v_eps)) / self.m_kg

    def do_step(self, current_time, step_size):
        if current_time >= self.fail_after:
            self.log(f"stage hit its end stop at t = {current_time}", Fmi2Status.error)
            return False
        t, t_end = self._t, current_time + step_size
        x, v, hs = self._x, self._v, self.h_int
        while t < t_end:
            rem = t_end - t
            h = rem if rem <= hs * (1.0 + 1e-9) else hs
            k1x, k1v = v, self._a(v)
            k2x, k2v = v + k1v * h / 2, self._a(v + k1v * h / 2)
            k3x, k3v = v + k2v * h / 2, self._a(v + k2v * h / 2)
            k4x, k4v = v + k3v * h, self._a(v + k3v * h)
            x += (k1x + 2 * k2x + 2 * k3x + k4x) * h / 6
            v += (k1v + 2 * k2v + 2 * k3v + k4v) * h / 6
            t = t_end if h == rem else t + h
        self._t, self._x, self._v = t_end, x, v
        self.x_mm = x * 1e3
        self.x_meas_mm = self.x_mm if t_end < self.nan_after else float("nan")
        self.v_mm_s = v * 1e3
        self.steps_taken += 1
        return True
