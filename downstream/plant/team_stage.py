"""Our stage, exported with pythonfmu: a linear motor on an air bearing.

    m x'' = F - c x' + m a_floor sin(2 pi f_floor t)

Input ``F`` [N]; outputs ``x_mm`` (true) and ``x_meas_mm`` (the encoder, 1 nm resolution)
[mm]; parameters ``m_kg``, ``c_visc`` [N s/m], ``a_floor`` [m/s^2] and ``f_floor`` [Hz]
(the floor's vibration, felt as an acceleration). RK4 with substeps of ``h_int`` [s].
"""

import math

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real


class TeamStage(Fmi2Slave):
    """Linear motor stage; positions in millimetres."""

    author = "stage team"
    description = "Air-bearing stage, force input, millimetre outputs"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.m_kg = 10.0
        self.c_visc = 14.196
        self.a_floor = 0.0
        self.f_floor = 1.0
        self.h_int = 1e-4
        self.F = 0.0
        self.x_mm = 0.0
        self.x_meas_mm = 0.0
        self._t = self._x = self._v = 0.0
        fixed = dict(causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
        out = dict(causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                   initial=Fmi2Initial.exact)
        for name in ("m_kg", "c_visc", "a_floor", "f_floor", "h_int"):
            self.register_variable(Real(name, **fixed))
        self.register_variable(Real("F", causality=Fmi2Causality.input, variability=Fmi2Variability.continuous))
        for name in ("x_mm", "x_meas_mm"):
            self.register_variable(Real(name, **out))

    def setup_experiment(self, start_time, stop_time, tolerance):
        self._t = start_time

    def _a(self, t, v):
        floor = self.a_floor * math.sin(2.0 * math.pi * self.f_floor * t)
        return (self.F - self.c_visc * v) / self.m_kg + floor

    def do_step(self, current_time, step_size):
        t, t_end = self._t, current_time + step_size
        x, v = self._x, self._v
        while t < t_end:
            h = min(self.h_int, t_end - t)
            k1x, k1v = v, self._a(t, v)
            k2x, k2v = v + k1v * h / 2, self._a(t + h / 2, v + k1v * h / 2)
            k3x, k3v = v + k2v * h / 2, self._a(t + h / 2, v + k2v * h / 2)
            k4x, k4v = v + k3v * h, self._a(t + h, v + k3v * h)
            x += (k1x + 2 * k2x + 2 * k3x + k4x) * h / 6
            v += (k1v + 2 * k2v + 2 * k3v + k4v) * h / 6
            t = t_end if t_end - t <= h else t + h
        self._t, self._x, self._v = t_end, x, v
        self.x_mm = x * 1e3
        self.x_meas_mm = round(x * 1e9) * 1e-6  # 1 nm encoder
        return True
