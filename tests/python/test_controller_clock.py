"""The FMI 3.0 controller's clock ``sample`` driven by fmpy, an independent master:
fmpy's Co-Simulation with Event Mode (FMU3Slave, eventModeUsed=True) and its
FMU3ScheduledExecution each run the closed loop equal to the FMU3Slave loop without Event
Mode, bit for bit, for every algorithm, with the clock's timing read from the FMU and its
ticks where the sample grid says; and ``wafer-fmu simulate --controller-interface`` gives
the same trace in each of its three modes."""

import xml.etree.ElementTree as ET
import zipfile

import numpy as np
import pytest
from conftest import ALGORITHMS, COLUMNS, Slave3, extracted, jacobi_loop3, load_csv
from fmpy import read_model_description
from fmpy.fmi3 import FMU3ScheduledExecution, FMU3Slave, fmi3Float64, fmi3IntervalQualifier, fmi3ValueReference

SETTINGS = dict(plant={"noise_seed": 4, "disturbance_amplitude": 0.03}, stop=0.8)
FMI3_INTERVAL_UNCHANGED = 1


def test_the_description_declares_the_clock_and_its_clocked_variables(fmus3):
    md = read_model_description(str(fmus3["WaferStageController"]))
    assert md.coSimulation.hasEventMode and md.scheduledExecution is not None
    clocks = [v for v in md.modelVariables if v.type == "Clock"]
    assert [(c.name, c.valueReference, c.causality, c.intervalVariability) for c in clocks] == [
        ("sample", 4000, "input", "constant")]
    # fmpy reads no timing attributes: the XML itself.
    with zipfile.ZipFile(fmus3["WaferStageController"]) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    (clock,) = root.iter("Clock")
    assert {k: clock.get(k) for k in ("intervalDecimal", "shiftDecimal", "resolution", "intervalCounter",
                                      "supportsFraction", "priority")} == {
        "intervalDecimal": "0.001", "shiftDecimal": "0.0", "resolution": "1000", "intervalCounter": "1",
        "supportsFraction": "true", "priority": "0"}
    clocked = sorted(v.name for v in md.modelVariables if v.clocks)
    inputs = ["position_measured", "reference_acceleration", "reference_position", "reference_velocity"]
    assert clocked == sorted(inputs + [u.variable.name for u in md.outputs])
    assert all(v.variability == "discrete" for v in md.modelVariables if v.clocks)
    # The outputs depend on the clock only (no direct feedthrough).
    assert all([d.name for d in u.dependencies] == ["sample"] for u in md.outputs)


class ClockedController:
    """The controller through fmpy for its clock: FMU3Slave with eventModeUsed=True, or
    FMU3ScheduledExecution."""

    def __init__(self, path, scheduled: bool):
        unzipdir, md = extracted(path)
        cls = FMU3ScheduledExecution if scheduled else FMU3Slave
        self.fmu = cls(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier,
                       instanceName="controller")
        if scheduled:
            self.fmu.instantiate()
        else:
            self.fmu.instantiate(eventModeUsed=True)
        self.scheduled = scheduled
        self.md = md
        self.vrs = {v.name: v for v in md.modelVariables}
        self.clock = self.vrs["sample"].valueReference
        self.inputs = [self.vrs[n].valueReference for n in
                       ("position_measured", "reference_position", "reference_velocity", "reference_acceleration")]
        self.current = [self.vrs["current"].valueReference]
        self.first = True

    def set(self, name, value):
        Slave3.set(self, name, value)

    def initialize(self, stop):
        """Initialization Mode, where the clock's timing is read (the standard's place for a
        constant clock), then Event Mode or Clock Activation Mode."""
        self.fmu.enterInitializationMode(startTime=0.0, stopTime=stop)
        vr = (fmi3ValueReference * 1)(self.clock)
        interval, qualifier, shift = (fmi3Float64 * 1)(), (fmi3IntervalQualifier * 1)(), (fmi3Float64 * 1)()
        self.fmu.getIntervalDecimal(vr, interval, qualifier)
        self.fmu.getShiftDecimal(vr, shift)
        self.fmu.exitInitializationMode()
        assert qualifier[0] == FMI3_INTERVAL_UNCHANGED
        return interval[0], shift[0]

    def tick(self, t, x):
        if self.scheduled:
            self.fmu.setFloat64(self.inputs, x)
            self.fmu.activateModelPartition(self.clock, t)
            return self.fmu.getFloat64(self.current)[0]
        if not self.first:
            self.fmu.enterEventMode()
        self.first = False
        self.fmu.setClock([self.clock], [True])
        self.fmu.setFloat64(self.inputs, x)
        need, terminate, _, _, defined, _ = self.fmu.updateDiscreteStates()
        assert not (need or terminate or defined)
        u = self.fmu.getFloat64(self.current)[0]
        self.fmu.enterStepMode()
        return u

    def step(self, t, h):
        if not self.scheduled:
            event, terminate, early, last = self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
            assert not (event or terminate or early) and last == t + h

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


def clocked_loop(fmus3, scheduled, controller, plant, stop, step=1e-3):
    """The Jacobi loop of conftest.jacobi_loop on the FMI 3.0 archives, with the
    controller ticked at every communication point that its clock's grid says is a tick."""
    traj = Slave3.open(fmus3["ScanTrajectory"], "trajectory")
    plnt = Slave3.open(fmus3["WaferStagePlant"], "plant")
    ctrl = ClockedController(fmus3["WaferStageController"], scheduled)
    try:
        plnt.set_all(plant)
        for k, v in controller.items():
            ctrl.set(k, v)
        n_steps = int(round(stop / step))
        traj.initialize(n_steps * step)
        plnt.initialize(n_steps * step)
        interval, shift = ctrl.initialize(n_steps * step)
        assert (interval, shift) == (1e-3, 0.0)
        r_vr = [traj.vr(n) for n in ("position", "velocity", "acceleration")]
        y_vr = [plnt.vr(n) for n in ("position_measured", "position")]
        rows = np.empty((n_steps + 1, len(COLUMNS)))
        ticks, k, u = [], 0, 0.0
        for n in range(n_steps + 1):
            t = n * step
            r = traj.read(r_vr)
            y = plnt.read(y_vr)
            if abs(t - (shift + k * interval)) <= 1e-9 * interval:
                u = ctrl.tick(t, [y[0], r[0], r[1], r[2]])
                ticks.append(t)
                k += 1
            rows[n] = (t, r[0], y[0], y[1], y[0] - r[0], y[1] - r[0], u)
            if n == n_steps:
                break
            plnt.write([plnt.vr("current")], [u])
            for s in (traj, ctrl, plnt):
                s.step(t, step)
    finally:
        for s in (traj, plnt, ctrl):
            s.close()
    return {name: rows[:, i] for i, name in enumerate(COLUMNS)}, ticks


@pytest.mark.parametrize("scheduled", [False, True], ids=["event-mode", "scheduled-execution"])
@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_fmpy_clocked_loops_equal_the_loop_without_clocks_bit_for_bit(fmus3, algorithm, scheduled):
    plain = jacobi_loop3(fmus3, controller={"algorithm": algorithm}, **SETTINGS)
    clocked, ticks = clocked_loop(fmus3, scheduled, {"algorithm": algorithm}, SETTINGS["plant"], SETTINGS["stop"])
    # A tick at every sample instant k T of the run.
    assert np.array_equal(ticks, np.arange(len(ticks)) * 1e-3) and len(ticks) == 801
    for name, column in plain.items():
        assert column.tobytes() == clocked[name].tobytes(), f"{algorithm}: column {name} differs"
    assert np.max(np.abs(plain["current"])) > 1e-3


def test_simulate_gives_the_same_trace_through_each_controller_interface(wafer_bin, fmus3, tmp_path):
    import subprocess

    dist3 = fmus3["WaferStageController"].parent
    traces, lines = {}, set()
    for interface in ("cs", "cs-events", "se"):
        csv = tmp_path / f"{interface}.csv"
        out = subprocess.run([str(wafer_bin), "simulate", "--fmus", str(dist3), "--stop", "0.8",
                              "--set", "plant.noise_seed=4", "--set", "plant.disturbance_amplitude=0.03",
                              "--controller-interface", interface, "--csv", str(csv)],
                             capture_output=True, text=True, check=True)
        lines.add(out.stdout)
        traces[interface] = csv.read_bytes()
    assert len(lines) == 1 and traces["cs"] == traces["cs-events"] == traces["se"]
    # And it is the fmpy loop's trace (ANN-FSA, the default algorithm).
    native = load_csv(tmp_path / "cs.csv")
    clocked, _ = clocked_loop(fmus3, True, {}, SETTINGS["plant"], SETTINGS["stop"])
    for name in COLUMNS:
        assert native[name].tobytes() == clocked[name].tobytes(), name
