"""The FMI 3.0 controller in fmusim 0.0.39 (the Reference-FMUs' simulator, built from
``tests/fmusim/`` by ``tests/fmusim/build.sh``), alone, fed from an input file with the
inputs a closed loop gave it at every 1 ms sample.

* Without Event Mode fmusim sets the inputs before each step and the controller samples
  inside fmi3DoStep; the current it prints equals the loop's current at every point.
* With ``--event-mode-used`` and a ``sample`` column (0 then 1 at each tick time, an input
  event), fmusim activates the clock at every tick from 1 ms on (fmi3SetClock in Event Mode,
  the inputs, fmi3UpdateDiscreteStates): the ticks are where the sample grid says, and the
  current equals the run without Event Mode. fmusim 0.0.39 applies no input in the Event
  Mode after initialization, so tick 0 cannot be activated: the controller runs it inside
  the first step, as it runs every tick a master leaves out.

fmusim prints Float64 values with ``%.16g``; the comparison is of that text, which the loop's
values are formatted to (16 significant digits, the last bit of a double aside)."""

import csv
import re
import subprocess

import numpy as np
import pytest
from conftest import REPO, Slave3, missing

STOP = 1.0
H = 1e-3


@pytest.fixture(scope="module")
def fmusim():
    p = subprocess.run(["bash", str(REPO / "tests/fmusim/build.sh")], capture_output=True, text=True)
    if p.returncode == 3:
        missing(f"fmusim cannot be built: {p.stderr.strip()}")
    assert p.returncode == 0, p.stderr
    return p.stdout.strip()


def loop_inputs(fmus3):
    """The FMI 3.0 Jacobi loop (conftest.jacobi_loop's scheme) recording the controller's
    four inputs and its current at every point."""
    traj = Slave3.open(fmus3["ScanTrajectory"], "trajectory")
    ctrl = Slave3.open(fmus3["WaferStageController"], "controller")
    plnt = Slave3.open(fmus3["WaferStagePlant"], "plant")
    n = int(round(STOP / H))
    rows = []
    try:
        plnt.set_all({"noise_seed": 4})
        for s in (traj, ctrl, plnt):
            s.initialize(n * H)
        r_vr = [traj.vr(v) for v in ("position", "velocity", "acceleration")]
        c_in = [ctrl.vr(v) for v in ("position_measured", "reference_position", "reference_velocity",
                                      "reference_acceleration")]
        for k in range(n + 1):
            t = k * H
            r = traj.read(r_vr)
            y = plnt.read([plnt.vr("position_measured")])
            u = ctrl.read([ctrl.vr("current")])
            rows.append((t, y[0], r[0], r[1], r[2], u[0]))
            if k == n:
                break
            ctrl.write(c_in, [y[0], r[0], r[1], r[2]])
            plnt.write([plnt.vr("current")], u)
            for s in (traj, ctrl, plnt):
                s.step(t, H)
    finally:
        for s in (traj, ctrl, plnt):
            s.close()
    return rows


def run(fmusim, archive, inputs, out, event_mode):
    cmd = [fmusim, "--interface-type", "cs", "--stop-time", str(STOP), "--output-interval", str(H),
           "--input-file", str(inputs), "--output-file", str(out), "--output-variable", "current",
           "--log-fmi-calls", "--fmi-log-file", str(out.with_suffix(".log"))]
    if event_mode:
        cmd.append("--event-mode-used")
    p = subprocess.run(cmd + [str(archive)], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stdout + p.stderr
    with open(out) as f:
        table = list(csv.reader(f))
    assert table[0] == ["time", "current"], table[0]
    # After an event fmusim prints the point again; the last row of each time is kept.
    last = {}
    for t, u in table[1:]:
        last[round(float(t) / H)] = u
    return last, out.with_suffix(".log").read_text()


def test_fmusim_runs_the_controller_with_and_without_event_mode_as_the_loop(fmusim, fmus3, tmp_path):
    rows = loop_inputs(fmus3)
    head = "time,position_measured,reference_position,reference_velocity,reference_acceleration"
    plain, ticked = [head], [head.replace("time,", "time,sample,")]
    for t, y, r, v, a, _ in rows:
        values = ",".join(repr(x) for x in (y, r, v, a))
        plain.append(f"{t!r},{values}")
        # The tick as an input event: the clock inactive, then active, at the same time.
        ticked.append(f"{t!r},0,{values}")
        ticked.append(f"{t!r},1,{values}")
    (tmp_path / "plain.csv").write_text("\n".join(plain) + "\n")
    (tmp_path / "ticked.csv").write_text("\n".join(ticked) + "\n")
    archive = fmus3["WaferStageController"]
    steps, _ = run(fmusim, archive, tmp_path / "plain.csv", tmp_path / "steps_out.csv", False)
    events, log = run(fmusim, archive, tmp_path / "ticked.csv", tmp_path / "events_out.csv", True)
    expected = {round(t / H): "%.16g" % u for t, *_, u in rows}
    assert len(steps) == len(events) == len(expected) == 1001
    for t in sorted(expected):
        assert steps[t] == expected[t], f"point {t}: fmusim without Event Mode {steps[t]}, the loop {expected[t]}"
        assert events[t] == steps[t], f"point {t}: fmusim with Event Mode {events[t]}, without {steps[t]}"
    assert max(abs(float(u)) for u in steps.values()) > 1e-3
    # The clock was activated in Event Mode at every tick from 1 ms to the stop time, each
    # followed by the discrete-state update; none refused.
    calls = log.splitlines()
    set_clock = [i for i, c in enumerate(calls) if c.startswith("fmi3SetClock(valueReferences={4000}")]
    assert len(set_clock) == 1000
    assert all(calls[i].endswith("-> OK") for i in set_clock)
    assert all(calls[i - 1].startswith("fmi3EnterEventMode()") for i in set_clock)
    steps_before = [c for c in calls if c.startswith("fmi3DoStep(")]
    times = [float(re.search(r"currentCommunicationPoint=([^,]+)", c).group(1)) for c in steps_before]
    assert np.allclose(np.diff(times), H, rtol=0, atol=1e-12)
    assert not any("-> Error" in c for c in calls)
