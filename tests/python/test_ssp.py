"""`wafer-fmu export --ssp`: the closed loop as an SSP 1.0 package, WaferStageLoop.ssp.

* the SSD validates against the SSP 1.0 schema that fmpy ships (lxml), and its structure
  is what the Open Simulation Platform needs: no system-level connectors, every connection
  between two FMU connectors with startElement and endElement, every declared input
  connected, connectors matching the FMUs' variables (kind, type, unit);
* the FMUs inside are the single archives, byte for byte;
* fmpy's ``simulate_ssp`` and libcosim's ``from_ssp_file`` run it, and both equal the fmpy
  Jacobi master of conftest.py (``jacobi_loop``) to 1e-9 of each signal's range.

Timing and initial values of the two engines, and what is compared:

* fmpy's simulate_ssp (fmpy/ssp/simulation.py) is Jacobi with a constant step h and
  ``time += h`` (accumulated, not n h: 6.796000000000604 after 6796 steps); it starts
  every connector at 0.0, so the first step sees zero inputs instead of the outputs at
  t = 0, and row n holds the connector values *after* the step from t_n (at t_{n+1}).
  The comparison therefore uses a plant without sensor noise (its reading at t = 0 is
  exactly 0, as are the reference and the controller's output, so zero inputs are the
  outputs at t = 0) and the Jacobi loop on fmpy's accumulated time grid. Measured: the
  traces are then identical for every controller. On the n h grid they are not: the
  accumulated time is up to 6e-13 s late, the reference differs by 1.5e-14 m, and a sensor
  reading near a 1 nm quantisation boundary rounds the other way (1e-9 m = 2.5e-8 of the
  range; PID's current then differs by 1.5e-4 of its range).
* libcosim (test_libcosim.py explains its timing: integer nanoseconds) ignores the
  Enumeration ``algorithm``; its start value is set by the export's --config. On its own
  time grid the Jacobi loop reproduces it bit for bit, for the default controller
  (ANN_FSA) too; against t_n = n h the PID loop agrees to 1e-9 of each signal's range.
"""

import json
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from conftest import ALGORITHMS, MODELS, jacobi_loop, rms
from fmpy import read_model_description
from lxml import etree

import fmpy

HERE = Path(__file__).resolve().parent
PRESETS = HERE.parents[1] / "presets" / "tuned"
SSP = "WaferStageLoop.ssp"
LOOP = ("ScanTrajectory", "WaferStageController", "WaferStagePlant")
ELEMENTS = {"trajectory": "ScanTrajectory", "controller": "WaferStageController", "plant": "WaferStagePlant"}
SCHEMA = Path(fmpy.__file__).parent / "ssp" / "schema" / "SystemStructureDescription.xsd"
OSP = "http://opensimulationplatform.com/SSP/OSPAnnotations"
NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
}
EXPECTED_CONNECTIONS = {
    ("trajectory", "position", "controller", "reference_position"),
    ("trajectory", "velocity", "controller", "reference_velocity"),
    ("trajectory", "acceleration", "controller", "reference_acceleration"),
    ("plant", "position_measured", "controller", "position_measured"),
    ("controller", "current", "plant", "current"),
}
STOP = 6.796  # the full scan
N_STEPS = 6796
STEP_NS = 1_000_000


@pytest.fixture(scope="module")
def library(fmus, tmp_path_factory):
    """The shared library inside the archives under test."""
    d = tmp_path_factory.mktemp("lib")
    with zipfile.ZipFile(fmus["WaferStageController"]) as z:
        z.extract("binaries/linux64/WaferStageController.so", d)
    return d / "binaries/linux64/WaferStageController.so"


@pytest.fixture(scope="module")
def export(wafer_bin, library, tmp_path_factory):
    """export(config_text) -> folder with the archives and WaferStageLoop.ssp (cached)."""
    cache = {}

    def run(config=""):
        if config not in cache:
            out = tmp_path_factory.mktemp("ssp_export")
            cmd = [str(wafer_bin), "export", "--ssp", "--out", str(out), "--library", str(library),
                   "--presets", str(PRESETS)]
            if config:
                (out / "config.toml").write_text(config)
                cmd += ["--config", str(out / "config.toml")]
            p = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
            assert p.returncode == 0, f"{' '.join(cmd)}: {p.stdout}{p.stderr}"
            assert f"wrote {out / SSP}" in p.stdout, p.stdout
            cache[config] = out
        return cache[config]

    return run


PID = '[controller]\nalgorithm = "PID"\n'


def archives(folder):
    return {m: folder / f"{m}.fmu" for m in MODELS}


def test_ssd_validates_against_the_ssp_1_0_schema(export):
    assert SCHEMA.is_file(), f"fmpy no longer ships {SCHEMA}"
    schema = etree.XMLSchema(file=str(SCHEMA))
    ssv_schema = etree.XMLSchema(file=str(SCHEMA.with_name("SystemStructureParameterValues.xsd")))
    with zipfile.ZipFile(export() / SSP) as z:
        for name in z.namelist():
            if name.endswith(".ssd"):
                doc = etree.fromstring(z.read(name))
                assert schema.validate(doc), name + ": " + "\n".join(f"line {e.line}: {e.message}" for e in schema.error_log)
            elif name.endswith(".ssv"):
                doc = etree.fromstring(z.read(name))
                assert ssv_schema.validate(doc), name + ": " + "\n".join(str(e) for e in ssv_schema.error_log)
        root = etree.fromstring(z.read("SystemStructure.ssd"))
    ok = schema.validate(root)
    assert ok, "\n".join(f"line {e.line}: {e.message}" for e in schema.error_log)
    assert root.get("version") == "1.0"
    # A broken document is refused (the validator is live).
    bad = etree.fromstring(etree.tostring(root))
    for c in bad.iterfind(".//ssd:Connection", NS):
        del c.attrib["endConnector"]
    assert not schema.validate(bad)


def test_ssd_structure_matches_the_fmus(export):
    folder = export()
    with zipfile.ZipFile(folder / SSP) as z:
        names = z.namelist()
        root = etree.fromstring(z.read("SystemStructure.ssd"))
        inner = {m: z.read(f"resources/{m}.fmu") for m in LOOP}
    ssds = ["SystemStructure.ssd", "Case2_paper.ssd", "Case1_tuned.ssd", "Case2_tuned.ssd"]
    sets = [f"parameters/{n}.ssv" for n in ("controller_paper", "controller_tuned", "plant_case1", "plant_case2")]
    assert names == ssds + sets + [f"resources/{m}.fmu" for m in LOOP]
    for m in LOOP:
        assert inner[m] == (folder / f"{m}.fmu").read_bytes(), f"{m}.fmu in the SSP differs from the single archive"

    system = root.find("ssd:System", NS)
    assert system.find("ssd:Connectors", NS) is None, "the system must have no connectors of its own"
    components = {c.get("name"): c for c in system.iterfind("ssd:Elements/ssd:Component", NS)}
    assert {k: Path(c.get("source")).stem for k, c in components.items()} == ELEMENTS
    declared = {}
    for name, comp in components.items():
        assert comp.get("source") == f"resources/{ELEMENTS[name]}.fmu"
        md = read_model_description(str(folder / f"{ELEMENTS[name]}.fmu"))
        variables = {v.name: v for v in md.modelVariables}
        for conn in comp.iterfind("ssd:Connectors/ssd:Connector", NS):
            v = variables.get(conn.get("name"))
            assert v is not None, f"{name}.{conn.get('name')} is not a variable of {ELEMENTS[name]}"
            assert conn.get("kind") == v.causality, f"{name}.{v.name}: kind {conn.get('kind')} != {v.causality}"
            typed = conn.find(f"ssc:{v.type}", NS)
            assert typed is not None and len(conn) == 1, f"{name}.{v.name}: connector type is not {v.type}"
            assert typed.get("unit") == v.unit, f"{name}.{v.name}: unit {typed.get('unit')} != {v.unit}"
            declared[(name, v.name)] = v.causality
    units = {u.get("name"): u for u in root.iterfind("ssd:Units/ssc:Unit", NS)}
    assert set(units) == {
        c[0].get("unit") for comp in components.values() for c in comp.iterfind(".//ssd:Connector", NS)
    } - {None}
    # Each unit as the FMU defines it.
    md = read_model_description(str(folder / "WaferStagePlant.fmu"))
    for u in md.unitDefinitions:
        if u.name in units:
            base = units[u.name].find("ssc:BaseUnit", NS)
            assert {k: float(v) for k, v in base.attrib.items()} == {
                k: float(getattr(u.baseUnit, k)) for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
                if getattr(u.baseUnit, k, 0)
            }, u.name
    # The communication step for OSP tools, and the parameter sets bound per component.
    algo = root.find("ssd:DefaultExperiment/ssd:Annotations/ssc:Annotation/osp:Algorithm/osp:FixedStepAlgorithm",
                     {**NS, "osp": OSP})
    assert algo is not None and float(algo.get("baseStepSize")) == 1e-3
    bound = {name: [b.get("source") for b in c.iterfind("ssd:ParameterBindings/ssd:ParameterBinding", NS)]
             for name, c in components.items()}
    assert bound == {"trajectory": [], "controller": ["parameters/controller_paper.ssv"],
                     "plant": ["parameters/plant_case1.ssv"]}

    connections = set()
    for c in system.iterfind("ssd:Connections/ssd:Connection", NS):
        start, end = c.get("startElement"), c.get("endElement")
        assert start in components and end in components, f"connection {dict(c.attrib)} leaves the FMUs"
        assert declared.get((start, c.get("startConnector"))) == "output", dict(c.attrib)
        assert declared.get((end, c.get("endConnector"))) == "input", dict(c.attrib)
        connections.add((start, c.get("startConnector"), end, c.get("endConnector")))
    assert connections == EXPECTED_CONNECTIONS
    inputs = {k for k, causality in declared.items() if causality == "input"}
    assert inputs == {(e, i) for _, _, e, i in connections}, "every declared input must be connected (fmpy)"

    exp = root.find("ssd:DefaultExperiment", NS)
    md = read_model_description(str(folder / "ScanTrajectory.fmu"))
    assert float(exp.get("startTime")) == 0.0
    assert float(exp.get("stopTime")) == float(md.defaultExperiment.stopTime)


def test_ssp_is_rebuilt_byte_identical(export, wafer_bin, library, tmp_path):
    first = (export() / SSP).read_bytes()
    p = subprocess.run(
        [str(wafer_bin), "export", "--ssp", "--out", str(tmp_path), "--library", str(library),
         "--presets", str(PRESETS)],
        capture_output=True, text=True, timeout=60,
    )
    assert p.returncode == 0, p.stderr
    assert (tmp_path / SSP).read_bytes() == first


def test_export_without_ssp_writes_none(wafer_bin, library, tmp_path):
    p = subprocess.run(
        [str(wafer_bin), "export", "--out", str(tmp_path), "--library", str(library)],
        capture_output=True, text=True, timeout=60,
    )
    assert p.returncode == 0, p.stderr
    assert not (tmp_path / SSP).exists()


def compare(got, want, what, tol=1e-9):
    """max |got - want| <= tol * max |want|, per signal."""
    for name in want:
        scale = np.max(np.abs(want[name]))
        assert scale > 0, f"{what}: {name} is identically zero"
        dev = np.max(np.abs(got[name] - want[name]))
        assert dev <= tol * scale, f"{what}: {name} deviates by {dev:.3e} (scale {scale:.3e})"


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_fmpy_simulate_ssp_equals_the_jacobi_loop(export, algorithm):
    from fmpy.ssp.simulation import simulate_ssp

    folder = export(f'[controller]\nalgorithm = "{algorithm}"\n[plant]\nsensor_noise = 0.0\n')
    r = simulate_ssp(str(folder / SSP), stop_time=STOP, step_size=1e-3)
    # `time += h` accumulates: the last comparison point may come one step late or early.
    assert abs(len(r) - N_STEPS) <= 1, len(r)
    n = min(len(r), N_STEPS)
    # fmpy's time grid: t_0 = 0, t_{n+1} = t_n + h in floating point.
    grid = [0.0]
    for _ in range(N_STEPS + 1):
        grid.append(grid[-1] + 1e-3)
    ours = jacobi_loop(archives(folder), stop=STOP, time_of=lambda k: grid[k])
    assert ours["measured"][0] == 0.0 and ours["reference"][0] == 0.0 and ours["current"][0] == 0.0, (
        "zero initial connectors equal the outputs at t = 0 only for a noise-free plant at rest"
    )
    # Row k of simulate_ssp: the values after the step from t_k, i.e. at t_{k+1}.
    got = {
        "reference": r["trajectory.position"][:n],
        "measured": r["plant.position_measured"][:n],
        "position": r["plant.position"][:n],
        "current": r["controller.current"][:n],
    }
    want = {k: ours[k][1 : n + 1] for k in got}
    compare(got, want, "fmpy simulate_ssp")
    # The connections deliver what they should: inputs after the step are the outputs.
    assert np.array_equal(r["controller.position_measured"], r["plant.position_measured"])
    assert np.array_equal(r["plant.current"], r["controller.current"])
    assert np.array_equal(r["controller.reference_velocity"], r["trajectory.velocity"])
    e = got["measured"] - got["reference"]
    assert abs(rms(e) / rms(ours["error"][1 : n + 1]) - 1) <= 1e-9
    assert rms(e) > 0.5e-6, "the paper's gains track to um, not to zero: is the loop closed?"


def test_fmpy_simulate_ssp_runs_the_default_package(export):
    """The default package (ANN_FSA, noisy sensor) in fmpy: the paper's controller tracks
    to 1.82 um RMS (docs/model.md §6.3, one seed, Case 1). Its super-twisting limit cycle is
    sensitive to the first-step and time-grid differences (module doc), so the RMS error is
    compared with the Jacobi loop's to the seed-to-seed spread of ANN-FSA's RMS (a different
    first step is another realisation of the same limit cycle): std 3 nm = 1.7e-3 relative
    over seeds 1-10, bound 1.7e-3 (measured 7.4e-4 with this plant, 7.4e-5 with the first). The
    stated figure is given to 3 digits (rounding <= 0.3 %) and moves by a few nm from seed
    to seed (std 3 nm over seeds 1-10, <= 0.3 %): 1 %."""
    from fmpy.ssp.simulation import simulate_ssp

    folder = export()
    r = simulate_ssp(str(folder / SSP), stop_time=STOP, step_size=1e-3)
    e = r["plant.position_measured"] - r["trajectory.position"]
    ours = jacobi_loop(archives(folder), stop=STOP)
    assert abs(rms(e) / rms(ours["error"]) - 1) <= 1.7e-3, (rms(e), rms(ours["error"]))
    assert rms(e) == pytest.approx(1.82e-6, rel=0.01), rms(e)


def run_libcosim(ssp, tmp_path):
    out = tmp_path / "libcosim_ssp.npz"
    cfg = {"ssp": str(ssp), "step_ns": STEP_NS, "stop_ns": N_STEPS * STEP_NS, "out": str(out)}
    p = subprocess.run(
        [sys.executable, str(HERE / "libcosim_ssp.py"), json.dumps(cfg)], capture_output=True, text=True, timeout=120
    )
    tail = "\n".join((p.stdout + p.stderr).splitlines()[-30:])
    assert p.returncode == 0, f"libcosim from_ssp_file failed ({p.returncode}):\n{tail}"
    with np.load(out) as z:
        return {k: z[k] for k in z.files}


def libcosim_time(n):
    return (n * STEP_NS) / 1e9


PAIRS = [
    ("trajectory.position", "reference"),
    ("plant.position_measured", "measured"),
    ("plant.position", "position"),
    ("controller.current", "current"),
]


@pytest.mark.parametrize("config", ["", PID], ids=["ANN_FSA", "PID"])
def test_libcosim_from_ssp_file_equals_the_jacobi_loop(export, config, tmp_path):
    folder = export(config)
    lc = run_libcosim(folder / SSP, tmp_path)
    assert lc["ignored_enumeration"], "libcosim now sees `algorithm`"
    assert lc["num_slaves"] == 3
    assert np.array_equal(lc["time_ns"], np.arange(N_STEPS + 1) * STEP_NS)
    same_grid = jacobi_loop(archives(folder), stop=STOP, time_of=libcosim_time)
    for lc_name, col in PAIRS:
        assert np.array_equal(lc[lc_name], same_grid[col]), f"{lc_name} differs from the Jacobi loop on libcosim's grid"
    # Jacobi through the SSD's connections: inputs during the step to t_{n+1} are the outputs at t_n.
    assert np.array_equal(lc["controller.position_measured"][1:], lc["plant.position_measured"][:-1])
    assert np.array_equal(lc["plant.current"][1:], lc["controller.current"][:-1])
    assert np.array_equal(lc["controller.reference_acceleration"][1:], lc["trajectory.acceleration"][:-1])
    if config == PID:
        ours = jacobi_loop(archives(folder), stop=STOP)
        compare({col: lc[n] for n, col in PAIRS}, {col: ours[col] for _, col in PAIRS}, "libcosim SSP (PID)")
        e = lc["plant.position_measured"] - lc["trajectory.position"]
        assert abs(rms(e) / rms(ours["error"]) - 1) <= 1e-9


def tuned_gains(controller="ANN-FSA"):
    """The [controller] gains of a tuned preset (the numbers only)."""
    import tomllib

    with open(PRESETS / f"{controller}.toml", "rb") as f:
        section = tomllib.load(f)["controller"]
    return {k: v for k, v in section.items() if k != "algorithm"}


@pytest.mark.parametrize(
    "variant, plant, gains",
    [("Case2_paper.ssd", {"disturbance_amplitude": 0.03}, False), ("Case1_tuned.ssd", {}, True),
     ("Case2_tuned.ssd", {"disturbance_amplitude": 0.03}, True)],
)
def test_libcosim_applies_each_variants_parameter_sets(export, tmp_path, variant, plant, gains):
    """Each SSD variant binds its .ssv files; libcosim applies them (fmpy 0.3.32 does not),
    and its step comes from the SSD's OSP annotation (no step_size given)."""
    folder = export()
    unpacked = tmp_path / "unpacked"
    with zipfile.ZipFile(folder / SSP) as z:
        z.extractall(unpacked)
    out = tmp_path / "variant.npz"
    cfg = {"ssp": str(unpacked / variant), "step_ns": None, "expected_step_ns": STEP_NS,
           "stop_ns": N_STEPS * STEP_NS, "out": str(out)}
    p = subprocess.run([sys.executable, str(HERE / "libcosim_ssp.py"), json.dumps(cfg)],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, (p.stdout + p.stderr)[-3000:]
    with np.load(out) as z:
        lc = {k: z[k] for k in z.files}
    assert np.array_equal(lc["time_ns"], np.arange(N_STEPS + 1) * STEP_NS), "the annotation's 1 ms step"
    ours = jacobi_loop(archives(folder), plant=plant, controller=tuned_gains() if gains else {}, stop=STOP)
    default = jacobi_loop(archives(folder), stop=STOP)
    for lc_name, col in PAIRS:
        assert np.array_equal(lc[lc_name], ours[col]), f"{variant}: {lc_name} differs from the Jacobi loop"
    assert not np.array_equal(ours["current"], default["current"]), "the variant must change the loop"
