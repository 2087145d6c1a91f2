"""The FMI 3.0 archives (``wafer-fmu export --fmi-version 3``): fmpy's validator finds no
problem, fmpy's simulate_fmu runs each alone, the description follows the TOML source with
FMI 3.0's types and value references, an FMU3Slave Jacobi loop equals the FMI 2.0 loop bit
for bit for every algorithm, and the testbed's one-step scan gives the FMI 2.0 metrics."""

import tomllib

import numpy as np
import pytest
from conftest import ALGORITHMS, MODELS, REPO, Slave, Slave3, dist_dir, jacobi_loop, jacobi_loop3
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

ALL = MODELS + ("WaferStageTestbed",)


def toml_source(model):
    with open(REPO / "modelDescription" / f"{model}.toml", "rb") as f:
        return tomllib.load(f)


def toml_variables(model):
    return toml_source(model)["variable"]


FMI3_TYPE = {"Real": "Float64", "Integer": "Int32", "Enumeration": "Enumeration", "Boolean": "Boolean"}


@pytest.mark.parametrize("model", ALL)
def test_fmpy_validate_fmu_finds_no_problem(fmus3, model):
    assert validate_fmu(str(fmus3[model])) == []


@pytest.mark.parametrize("model", MODELS)
def test_description_is_fmi3_and_follows_the_toml_source(fmus3, model):
    md = read_model_description(str(fmus3[model]))
    assert md.fmiVersion == "3.0" and md.coSimulation.modelIdentifier == model
    time = [v for v in md.modelVariables if v.causality == "independent"]
    assert [(v.name, v.type, v.valueReference, v.variability) for v in time] == [("time", "Float64", 0, "continuous")]
    # The clocks ([[clock]] in the TOML: the controller's sample) follow time.
    clocks = [v for v in md.modelVariables if v.type == "Clock"]
    assert [c.name for c in clocks] == [c["name"] for c in toml_source(model).get("clock", [])]
    variables = [v for v in md.modelVariables if v.causality != "independent" and v.type != "Clock"]
    expected = toml_variables(model)
    assert [v.name for v in variables] == [e["name"] for e in expected]
    for v, e in zip(variables, expected):
        assert v.type == FMI3_TYPE[e["type"]], e["name"]
        # A clocked variable is discrete in FMI 3.0, as the standard requires.
        variability = "discrete" if e.get("clocks") else e["variability"]
        assert v.causality == e["causality"] and v.variability == variability, e["name"]
        assert sorted(c.name for c in (v.clocks or [])) == sorted(e.get("clocks", [])), e["name"]
    vrs = [v.valueReference for v in md.modelVariables]
    assert len(set(vrs)) == len(vrs), "FMI 3.0 value references must be unique across types"
    assert [u.variable.name for u in md.outputs] == [v.name for v in variables if v.causality == "output"]
    # Each output depends on the knowns its TOML declares (time: the independent variable).
    by_name = {v.name: v for v in md.modelVariables}
    declared = {e["name"]: e.get("dependencies", []) for e in expected}
    for u in md.outputs:
        assert sorted(d.name for d in (u.dependencies or [])) == sorted(declared[u.variable.name]), u.variable.name
        assert all(by_name[d] is not None for d in declared[u.variable.name])


@pytest.mark.parametrize("model", ALL)
def test_simulate_fmu_runs_each_alone(fmus3, model):
    r = simulate_fmu(str(fmus3[model]), stop_time=0.5, output_interval=1e-3)
    assert r["time"][0] == 0.0 and r["time"][-1] == pytest.approx(0.5)
    for name in r.dtype.names:
        if r[name].dtype.kind == "f":
            assert np.all(np.isfinite(r[name])), name


def test_the_trajectory_alone_matches_fmi2(fmus, fmus3):
    a = simulate_fmu(str(fmus["ScanTrajectory"]), stop_time=1.0, output_interval=1e-3)
    b = simulate_fmu(str(fmus3["ScanTrajectory"]), stop_time=1.0, output_interval=1e-3)
    for name in ("position", "velocity", "acceleration", "jerk"):
        assert np.array_equal(a[name], b[name]), name


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_fmu3slave_loop_equals_the_fmi2_loop_bit_for_bit(fmus, fmus3, algorithm):
    settings = dict(
        controller={"algorithm": algorithm},
        plant={"noise_seed": 4, "disturbance_amplitude": 0.03},
        stop=1.5,
    )
    two = jacobi_loop(fmus, **settings)
    three = jacobi_loop3(fmus3, **settings)
    for name, column in two.items():
        assert column.tobytes() == three[name].tobytes(), f"{algorithm}: column {name} differs"


def test_fmu3slave_loop_over_the_whole_scan_reads_the_duration(fmus, fmus3):
    two = jacobi_loop(fmus, controller={"algorithm": "PID"})
    three = jacobi_loop3(fmus3, controller={"algorithm": "PID"})
    assert two["time"][-1] == pytest.approx(6.796)
    assert two["error"].tobytes() == three["error"].tobytes()


def test_the_testbed_runs_a_scan_in_one_step_with_the_fmi2_metrics(fmus3):
    outs = ["rms_error", "peak_error", "current_rms"]
    two = Slave.open(dist_dir() / "WaferStageTestbed.fmu", "testbed2")
    three = Slave3.open(fmus3["WaferStageTestbed"], "testbed3")
    try:
        for s in (two, three):
            s.set("controller.algorithm", "FOSTA")
            s.initialize(6.796)
        two.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=6.796)
        event, terminate, early, last = three.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=6.796)
        assert (event, terminate, early, last) == (False, False, False, 6.796)
        a = two.fmu.getReal([two.vr(n) for n in outs])
        b = three.fmu.getFloat64([three.vr(n) for n in outs])
        assert a == b and a[0] > 0.0
        assert three.fmu.getFloat64([0]) == [6.796]
    finally:
        two.close()
        three.close()


@pytest.mark.parametrize("model", ALL)
def test_the_documentation_page_shows_the_fmi3_description(fmus3, model):
    """The page of an FMI 3.0 archive lists its value references and types, names the FMI 3.0
    binaries and functions, and is well-formed XML."""
    import zipfile

    from lxml import etree

    with zipfile.ZipFile(fmus3[model]) as z:
        page = z.read("documentation/index.html")
        md = etree.fromstring(z.read("modelDescription.xml"))
    doc = etree.fromstring(page)
    text = page.decode("utf-8")
    assert "3.0, Co-Simulation" in text and f"binaries/x86_64-linux/{model}.so" in text
    assert "fmi3InstantiateCoSimulation" in text and "fmi2" not in text
    rows = {tr.get("id")[2:]: [td.xpath("string()") for td in tr.findall("td")] for tr in doc.iter("tr") if (tr.get("id") or "").startswith("v-")}
    variables = [v for v in md.find("ModelVariables") if v.get("causality") != "independent"]
    assert list(rows) == [v.get("name") for v in variables]
    for v in variables:
        cells = rows[v.get("name")]
        assert cells[2] == v.get("valueReference"), v.get("name")
        assert cells[6].split()[0] == v.tag, v.get("name")
