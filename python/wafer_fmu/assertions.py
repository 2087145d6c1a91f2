"""The loop's figures and assertions in a control engineer's words.

A trace is the dict that :func:`wafer_fmu.closed_loop` returns (``time`` [s],
``reference``, ``measured``, ``position``, ``error``, ``true_error`` [m], ``current`` [A]).
Every figure is in SI units; the messages speak micrometres and seconds::

    RMS 2.31 um > 2.00 um allowed, peak at t = 0.412 s in the acceleration phase

The error is the measured one (measured position - reference, as the sensor reads it) unless
``error="true"`` asks for the stage's true error (true position - reference); the messages
of the true error say so (``true-error RMS 3.42 um > ...``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

Trace = Mapping[str, np.ndarray]

#: ``error=`` -> (the trace's column, the messages' prefix).
ERRORS = {"measured": ("error", ""), "true": ("true_error", "true-error ")}

#: The phases of a scan, as :func:`phase_at` names them.
PHASES = ("acceleration phase", "deceleration phase", "constant-velocity phase", "dwell")


def phase_at(trace: Trace, i: int) -> str:
    """The phase of the scan at sample ``i``, from the reference's velocity and
    acceleration (finite differences): the acceleration or deceleration phase where
    |a| > 2 % of its peak, else the constant-velocity phase where |v| > 2 % of its peak,
    else the dwell."""
    t, r = np.asarray(trace["time"]), np.asarray(trace["reference"])
    if len(t) < 3:
        return "dwell"
    v = np.gradient(r, t)
    a = np.gradient(v, t)
    vmax, amax = float(np.abs(v).max()), float(np.abs(a).max())
    if amax > 0 and abs(a[i]) > 0.02 * amax:
        return "acceleration phase" if a[i] * v[i] >= 0 else "deceleration phase"
    if vmax > 0 and abs(v[i]) > 0.02 * vmax:
        return "constant-velocity phase"
    return "dwell"


@dataclass(frozen=True)
class Figures:
    """RMS and peak of the tracking error [m], where the peak is (time [s], phase), and the
    RMS and peak of the current [A], over ``[start, stop]`` [s] of the trace."""

    rms_error: float
    peak_error: float
    peak_time: float
    peak_phase: str
    rms_current: float
    peak_current: float
    start: float
    stop: float

    def describe(self) -> str:
        return (f"RMS {self.rms_error * 1e6:.2f} um, peak {self.peak_error * 1e6:.2f} um at t = {self.peak_time:.3f} s "
                f"in the {self.peak_phase}, RMS current {self.rms_current:.3f} A")


def _column(error: str) -> tuple[str, str]:
    if error not in ERRORS:
        raise ValueError(f"error = {error!r}; expected 'measured' (measured - reference) or 'true' "
                         "(true position - reference)")
    return ERRORS[error]


def figures(trace: Trace, start: float | None = None, stop: float | None = None, error: str = "measured") -> Figures:
    """The figures of ``trace`` over the window ``[start, stop]`` [s] (default: all of it),
    of the measured error or (``error="true"``) of the true error."""
    t = np.asarray(trace["time"])
    e = np.asarray(trace[_column(error)[0]])
    u = np.asarray(trace["current"])
    sel = np.ones(len(t), dtype=bool)
    if start is not None:
        sel &= t >= start
    if stop is not None:
        sel &= t <= stop
    if not sel.any():
        raise ValueError(f"the window [{start}, {stop}] s holds no sample of the trace ({t[0]} to {t[-1]} s)")
    idx = np.flatnonzero(sel)
    i = int(idx[np.argmax(np.abs(e[idx]))])
    return Figures(
        rms_error=float(np.sqrt(np.mean(e[idx] ** 2))),
        peak_error=float(abs(e[i])),
        peak_time=float(t[i]),
        peak_phase=phase_at(trace, i),
        rms_current=float(np.sqrt(np.mean(u[idx] ** 2))),
        peak_current=float(np.abs(u[idx]).max()),
        start=float(t[idx[0]]),
        stop=float(t[idx[-1]]),
    )


def _window(f: Figures, start, stop) -> str:
    return "" if start is None and stop is None else f" over t = {f.start:.3f} .. {f.stop:.3f} s"


def assert_rms_below(trace: Trace, limit_um: float, start: float | None = None, stop: float | None = None,
                     error: str = "measured") -> Figures:
    """Fails unless the RMS tracking error (``error``: "measured" or "true") is at most
    ``limit_um`` [um]; returns the figures.

    ``AssertionError: RMS 2.31 um > 2.00 um allowed, peak at t = 0.412 s in the acceleration phase``"""
    __tracebackhide__ = True  # pytest: the report points at the test's line
    f = figures(trace, start, stop, error)
    if not f.rms_error * 1e6 <= limit_um:
        raise AssertionError(
            f"{_column(error)[1]}RMS {f.rms_error * 1e6:.2f} um > {limit_um:.2f} um allowed{_window(f, start, stop)}, "
            f"peak at t = {f.peak_time:.3f} s in the {f.peak_phase} ({f.peak_error * 1e6:.2f} um)")
    return f


def assert_peak_below(trace: Trace, limit_um: float, start: float | None = None, stop: float | None = None,
                      error: str = "measured") -> Figures:
    """Fails unless the largest |tracking error| (``error``: "measured" or "true") is at most
    ``limit_um`` [um].

    ``AssertionError: peak 5.12 um > 4.00 um allowed at t = 0.412 s in the acceleration phase (RMS 1.81 um)``"""
    __tracebackhide__ = True  # pytest: the report points at the test's line
    f = figures(trace, start, stop, error)
    if not f.peak_error * 1e6 <= limit_um:
        raise AssertionError(
            f"{_column(error)[1]}peak {f.peak_error * 1e6:.2f} um > {limit_um:.2f} um allowed{_window(f, start, stop)} at "
            f"t = {f.peak_time:.3f} s in the {f.peak_phase} (RMS {f.rms_error * 1e6:.2f} um)")
    return f


def assert_current_below(trace: Trace, limit_a: float) -> Figures:
    """Fails unless the controller's current stays within ``limit_a`` [A] in magnitude."""
    __tracebackhide__ = True  # pytest: the report points at the test's line
    f = figures(trace)
    if not f.peak_current <= limit_a:
        i = int(np.argmax(np.abs(np.asarray(trace["current"]))))
        t = float(np.asarray(trace["time"])[i])
        raise AssertionError(f"current {f.peak_current:.3f} A > {limit_a:.3f} A allowed at t = {t:.3f} s "
                             f"in the {phase_at(trace, i)}")
    return f


def assert_traces_equal(got: Trace, want: Trace, columns=("time", "reference", "measured", "position", "error",
                                                          "true_error", "current")) -> None:
    """Fails unless both traces are equal bit for bit, naming the first sample that differs."""
    __tracebackhide__ = True  # pytest: the report points at the test's line
    for c in columns:
        a, b = np.asarray(got[c]), np.asarray(want[c])
        if a.shape != b.shape:
            raise AssertionError(f"{c}: {a.shape[0]} samples against {b.shape[0]}")
        diff = np.flatnonzero(a.view(np.uint64) != b.view(np.uint64)) if a.dtype == b.dtype == np.float64 \
            else np.flatnonzero(a != b)
        if diff.size:
            i = int(diff[0])
            t = np.asarray(got["time"])[i]
            raise AssertionError(f"{c} differs at {diff.size} samples, first at t = {t:.6f} s: {a[i]!r} != {b[i]!r}")
