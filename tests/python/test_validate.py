"""Static checks of the archives: fmpy's validator (API and CLI) and fmutool -check on all
four (the three loop FMUs and the testbed), and the loop FMUs' modelDescription.xml against
modelDescription/*.toml, the source of truth."""

import re
import subprocess
import tomllib
import zipfile

import pytest
from conftest import ARCHIVES, MODELS, REPO, tool
from fmpy import read_model_description
from fmpy.validation import validate_fmu
from lxml import etree


def toml_variables(model):
    with open(REPO / "modelDescription" / f"{model}.toml", "rb") as f:
        return tomllib.load(f)["variable"]


@pytest.mark.parametrize("model", ARCHIVES)
def test_fmpy_validate_fmu_finds_no_problem(archives, model):
    assert validate_fmu(str(archives[model])) == []


@pytest.mark.parametrize("model", ARCHIVES)
def test_fmpy_validate_cli_exits_0(archives, model):
    p = subprocess.run([tool("fmpy"), "validate", str(archives[model])], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "No problems found" in p.stdout


@pytest.mark.parametrize("model", ARCHIVES)
def test_fmutool_check_exits_0_without_error(archives, model):
    p = subprocess.run([tool("fmutool"), "-input", str(archives[model]), "-check"], capture_output=True, text=True, timeout=60)
    out = p.stdout + p.stderr
    assert p.returncode == 0, out
    # fmutool logs "LEVEL | message"; its success line itself contains the word "error".
    bad = [
        line for line in out.splitlines()
        if re.match(r"\s*(ERROR|CRITICAL|WARNING)\b", line)
        or (re.search(r"error", line, re.I) and "No semantic error against the FMI-2" not in line)
    ]
    assert bad == [], out
    assert "This FMU seems to be compliant with FMI-2.0" in out
    assert "No semantic error against the FMI-2" in out


@pytest.mark.parametrize("model", MODELS)
def test_model_description_matches_the_toml_source(fmus, model):
    md = read_model_description(str(fmus[model]))
    assert md.fmiVersion == "2.0"
    assert md.modelName == model
    assert md.coSimulation is not None and md.coSimulation.modelIdentifier == model
    assert re.fullmatch(r"\{[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}\}", md.guid), md.guid
    # The binary named after the model identifier is in the archive.
    with zipfile.ZipFile(fmus[model]) as z:
        assert f"binaries/linux64/{model}.so" in z.namelist()

    variables = {v.name: v for v in md.modelVariables}
    expected = toml_variables(model)
    assert [v.name for v in md.modelVariables] == [e["name"] for e in expected]
    for e in expected:
        v = variables[e["name"]]
        assert v.type == e["type"], e["name"]
        assert v.causality == e["causality"], e["name"]
        assert v.variability == e["variability"], e["name"]
        if "unit" in e:
            assert v.unit == e["unit"], e["name"]
        if "start" in e:
            start = e["start"]
            if isinstance(start, bool):
                assert v.start in ("true", "false", start), e["name"]
                assert (v.start in ("true", True)) == start, e["name"]
            else:
                assert float(v.start) == pytest.approx(float(start), rel=1e-15), e["name"]
        if e["causality"] == "calculatedParameter" or e.get("initial") == "calculated":
            assert v.start is None, f"{e['name']}: a calculated variable must not have a start value"

    # Value references are unique per type, every output is listed in ModelStructure/Outputs.
    seen = set()
    for v in md.modelVariables:
        key = ("Integer" if v.type == "Enumeration" else v.type, v.valueReference)
        assert key not in seen, f"value reference {key} used twice"
        seen.add(key)
    outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    assert [u.variable.name for u in md.outputs] == outputs


def test_guids_differ_between_models(archives):
    guids = {read_model_description(str(archives[m])).guid for m in ARCHIVES}
    assert len(guids) == len(ARCHIVES)


def test_spec_port_names_are_present(fmus):
    """docs/model.md §1.3: the names users connect to."""
    ports = {
        "ScanTrajectory": {"output": {"position", "velocity", "acceleration", "jerk"}, "input": set()},
        "WaferStagePlant": {
            "output": {"position_measured", "position", "velocity"},
            "input": {"current", "external_force"},
        },
        "WaferStageController": {
            "output": {"current", "tracking_error"},
            "input": {"position_measured", "reference_position", "reference_velocity", "reference_acceleration"},
        },
    }
    for model, want in ports.items():
        md = read_model_description(str(fmus[model]))
        for causality, names in want.items():
            have = {v.name for v in md.modelVariables if v.causality == causality}
            assert names <= have, f"{model} {causality}s {have} lack {names - have}"
            if causality == "input":
                assert have == names, f"{model} has unexpected inputs {have - names}"


def test_algorithm_is_the_enumeration_the_spec_defines(fmus):
    md = read_model_description(str(fmus["WaferStageController"]))
    alg = next(v for v in md.modelVariables if v.name == "algorithm")
    assert alg.type == "Enumeration" and alg.causality == "parameter"
    assert {i.name: int(i.value) for i in alg.declaredType.items} == {"PID": 1, "SMC": 2, "FOSTA": 3, "ANN_FSA": 4}
    assert int(alg.start) == 4


def test_controller_outputs_have_no_dependencies(fmus):
    """No direct feedthrough (docs/model.md §4.1): dependencies="" on every output, which
    fmpy reads as [] (an absent attribute, meaning "depends on everything", reads as None)."""
    md = read_model_description(str(fmus["WaferStageController"]))
    assert md.outputs, "no outputs in ModelStructure"
    for u in md.outputs:
        assert u.dependencies == [], f"{u.variable.name}: dependencies {u.dependencies}"
    # The same in the raw XML.
    with zipfile.ZipFile(fmus["WaferStageController"]) as z:
        root = etree.fromstring(z.read("modelDescription.xml"))
    unknowns = root.findall("ModelStructure/Outputs/Unknown")
    assert len(unknowns) == len(md.outputs)
    assert all(u.get("dependencies") == "" for u in unknowns)
