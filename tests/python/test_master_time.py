"""The same answer in every master (docs/model.md §1.4).

Masters keep time differently: fmpy's loops use t = n h, libcosim a nanosecond grid
(t = n 1e6 / 1e9), other engines add h to t at every step (after 6796 steps of 1 ms,
t = 6.796000000000604). Every FMU reads a communication point within 1e-6 of a period of
its own grid as that grid instant, so the closed loop is the same, bit for bit, in all
of them; with h = 0.5 ms (every other point the same instant as with 1 ms) it is the same
at the common points too, since the plant's substep grid and the controller's samples do
not move. Checked for all four algorithms over the full scan, Case 2 (the disturbance
depends on time) and a noise seed.
"""

from __future__ import annotations

import numpy as np
import pytest

from conftest import ALGORITHMS, jacobi_loop, rms

N = 6796
H = 1e-3
SETTINGS = dict(plant={"noise_seed": 3, "disturbance_amplitude": 0.03}, stop=N * H)
TRACES = ("reference", "measured", "position", "error", "true_error", "current")


def accumulated(n_points: int, h: float) -> list[float]:
    """t_0 = 0, t_{n+1} = t_n + h: the clock of a master that adds h at every step."""
    t = [0.0]
    for _ in range(n_points - 1):
        t.append(t[-1] + h)
    return t


ACC = accumulated(N + 1, H)


def test_the_clocks_really_differ():
    # Without the grid reading these masters would pass other times: the test means something.
    assert ACC[N] == pytest.approx(6.796, abs=1e-11) and ACC[N] != N * H
    assert sum(ACC[n] != n * H for n in range(N + 1)) > 1000
    assert sum((n * 1_000_000) / 1e9 != n * H for n in range(N + 1)) > 500


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_every_clock_gives_the_same_loop(fmus, algorithm):
    base = jacobi_loop(fmus, controller={"algorithm": algorithm}, **SETTINGS)
    variants = {
        "t accumulated by adding h": jacobi_loop(
            fmus, controller={"algorithm": algorithm}, time_of=lambda n: ACC[n], **SETTINGS
        ),
        "nanosecond grid": jacobi_loop(
            fmus, controller={"algorithm": algorithm}, time_of=lambda n: (n * 1_000_000) / 1e9, **SETTINGS
        ),
    }
    assert rms(base["error"]) > 1e-7
    for name, got in variants.items():
        assert len(got["error"]) == N + 1, name
        for col in TRACES:
            bad = np.flatnonzero(got[col] != base[col])
            assert bad.size == 0, (
                f"{algorithm}, {name}: {col} differs at {bad.size} points, first at t = {base['time'][bad[0]]}"
            )
        assert rms(got["error"]) == rms(base["error"])


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_half_the_step_gives_the_same_loop_at_the_common_points(fmus, algorithm):
    """h = 0.5 ms: every other point is an instant of the 1 ms loop. The controller samples
    and the trajectory are the same; the plant's DOPRI5 now also stops at the extra points,
    which changes its integration within its stated error (2e-11 m, docs/model.md §2.4), and
    its fixed-step RK4 (substeps on the same grid) gives the same bits."""
    base = jacobi_loop(fmus, controller={"algorithm": algorithm}, **SETTINGS)
    half = {k: v[::2] for k, v in jacobi_loop(fmus, controller={"algorithm": algorithm}, step=H / 2,
                                               **SETTINGS).items()}
    dev = np.max(np.abs(half["position"] - base["position"]))
    assert dev <= 2e-11, f"{algorithm}: the true position moved by {dev:.2e} m"
    # The 1 nm reading absorbs that: the loop is the same.
    for col in ("reference", "measured", "error", "current"):
        assert np.array_equal(half[col], base[col]), f"{algorithm}: {col} differs with h = 0.5 ms"
    assert abs(rms(half["error"]) / rms(base["error"]) - 1) <= 1e-12

    rk4 = {**SETTINGS["plant"], "integrator": 1}
    settings = {**SETTINGS, "plant": rk4}
    base = jacobi_loop(fmus, controller={"algorithm": algorithm}, **settings)
    half = jacobi_loop(fmus, controller={"algorithm": algorithm}, step=H / 2, **settings)
    for col in TRACES:
        assert np.array_equal(half[col][::2], base[col]), f"{algorithm}, RK4: {col} differs with h = 0.5 ms"
