"""Test plants that are not the project's own: C sources in ``tests/plants`` (the equations
of ``StiffStage`` and ``StickSlipStage`` and a small FMI glue written for these tests),
built here into FMI archives, and independent references for them.

* :data:`PLANTS` is one table per plant: every variable with its value reference,
  causality, unit and start value. It writes both ``modelDescription.xml`` and the C header
  ``plant_vars.h`` the sources compile against, so the two cannot disagree.
* :func:`build` compiles a plant with gcc against the FMI headers that ship with fmpy
  (``fmpy/c-code``) and zips it as one of :data:`KINDS`:
  ``me2`` (FMI 2.0 Model Exchange only), ``me3`` (FMI 3.0 Model Exchange only), ``cs3``
  (FMI 3.0 Co-Simulation, the plant's own fixed-step RK4 with event location) and ``cs2``
  (FMI 2.0 Co-Simulation, the same integrator; for the hosts that take Co-Simulation only).
* :class:`StiffReference` and :class:`StickSlipReference` integrate the same equations
  in numpy with ``scipy.integrate.solve_ivp(method="Radau", rtol=1e-12)``, the input held
  over each step, the events located by ``solve_ivp``'s ``events=`` and the sensor's samples
  taken at their instants: they never call the C code.
* :func:`reference_loop` closes the project's loop (trajectory and controller FMUs through
  fmpy's FMU2Slave, Jacobi, h = 1 ms, as ``python/wafer_fmu/loop.py``) around a reference
  plant instead of an FMU.

The CS archives are test plants, not accuracy references: their RK4 substep
(``h_int_s``) makes an error of its own, which the tests measure.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
import subprocess
import tempfile
import uuid
import zipfile
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np
from scipy.integrate import solve_ivp

HERE = Path(__file__).resolve().parent
SOURCES = HERE.parent / "plants"
KINDS = ("me2", "me3", "cs3", "cs2")
ME_KINDS = ("me2", "me3")

# The tolerance of every reference integration.
RTOL = 1e-12


def fmi_headers() -> Path:
    """The FMI 2.0 and 3.0 headers that ship inside the installed fmpy."""
    import fmpy

    d = Path(os.path.dirname(fmpy.__file__)) / "c-code"
    missing = [h for h in ("fmi2Functions.h", "fmi3Functions.h") if not (d / h).is_file()]
    assert not missing, f"fmpy's FMI headers {missing} not found in {d}"
    return d


# --------------------------------------------------------------------------------------
# The tables
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Var:
    name: str
    kind: str  # parameter, input, state, derivative, output, local, indicator, time
    start: float | None = None
    unit: str | None = None
    description: str = ""
    derivative_of: str | None = None  # for kind "derivative"
    nominal: float | None = None  # for kind "state"
    discrete: bool = False  # a discrete output or local
    cs_only: bool = False  # only in the Co-Simulation archives


@dataclass(frozen=True)
class Plant:
    id: str
    description: str
    variables: tuple[Var, ...]
    source: str
    needs_completed_integrator_step: bool
    stop_time: float = 0.5

    def var(self, name: str) -> Var:
        return next(v for v in self.variables if v.name == name)

    def vr(self, name: str) -> int:
        return [v.name for v in self.variables].index(name)

    @property
    def states(self) -> list[Var]:
        return [v for v in self.variables if v.kind == "state"]

    @property
    def indicators(self) -> list[Var]:
        return [v for v in self.variables if v.kind == "indicator"]

    def defaults(self) -> dict[str, float]:
        return {v.name: v.start for v in self.variables if v.kind == "parameter"}

    @property
    def token(self) -> str:
        digest = hashlib.sha256(json.dumps([self.id, [v.__dict__ for v in self.variables]],
                                           sort_keys=True).encode()).hexdigest()
        return "{" + str(uuid.UUID(digest[:32])) + "}"


P, I, X, D, O, L, Z, T = "parameter", "input", "state", "derivative", "output", "local", "indicator", "time"
TIME = Var("time", T, unit="s", description="simulation time")

STIFF = Plant(
    id="StiffStage",
    description="Linear-motor carriage behind a 30 us amplifier lag, with a 1.5 kHz flexible mode; "
                "current command in mA, positions in mm",
    source="stiff_stage.c",
    needs_completed_integrator_step=False,
    variables=(
        TIME,
        Var("m_carriage_kg", P, 9.5, "kg", "mass of the carriage (the encoder is on it)"),
        Var("m_flex_kg", P, 0.5, "kg", "mass of the flexible part"),
        Var("c_visc_Ns_per_m", P, 14.196, "N.s/m", "viscous friction of the carriage"),
        Var("kf_N_per_A", P, 33.2554, "N/A", "force constant of the motor"),
        Var("tau_amp_s", P, 30e-6, "s", "time constant of the current amplifier"),
        Var("f_flex_Hz", P, 1500.0, "Hz", "frequency of the flexible mode"),
        Var("zeta_flex", P, 0.03, None, "damping ratio of the flexible mode"),
        Var("h_int_s", P, 2e-6, "s", "RK4 substep of the Co-Simulation interface", cs_only=True),
        Var("i_cmd_mA", I, 0.0, "mA", "current command to the amplifier"),
        Var("x_m", X, 0.0, "m", "position of the carriage", nominal=1e-3),
        Var("v_m_s", X, 0.0, "m/s", "velocity of the carriage", nominal=1e-2),
        Var("x_flex_m", X, 0.0, "m", "position of the flexible part", nominal=1e-3),
        Var("v_flex_m_s", X, 0.0, "m/s", "velocity of the flexible part", nominal=1e-2),
        Var("F_N", X, 0.0, "N", "motor force (after the amplifier lag)", nominal=1.0),
        Var("der(x_m)", D, unit="m/s", derivative_of="x_m"),
        Var("der(v_m_s)", D, unit="m/s2", derivative_of="v_m_s"),
        Var("der(x_flex_m)", D, unit="m/s", derivative_of="x_flex_m"),
        Var("der(v_flex_m_s)", D, unit="m/s2", derivative_of="v_flex_m_s"),
        Var("der(F_N)", D, unit="N/s", derivative_of="F_N"),
        Var("x_mm", O, unit="mm", description="encoder: position of the carriage"),
        Var("x_flex_mm", O, unit="mm", description="position of the flexible part"),
    ),
)

STICK_SLIP = Plant(
    id="StickSlipStage",
    description="Carriage with stiction and Coulomb friction (stuck/sliding), a force amplifier lag, "
                "a sampled position sensor and a crash limit; force command in N, positions in mm",
    source="stick_slip_stage.c",
    needs_completed_integrator_step=True,
    variables=(
        TIME,
        Var("m_kg", P, 10.0, "kg", "moving mass"),
        Var("c_visc_Ns_per_m", P, 14.196, "N.s/m", "viscous friction"),
        Var("F_coulomb_N", P, 0.8, "N", "sliding (Coulomb) friction"),
        Var("F_static_N", P, 1.2, "N", "stiction: the force that breaks a stuck carriage loose"),
        Var("tau_amp_s", P, 2e-4, "s", "time constant of the force amplifier"),
        Var("T_sample_s", P, 5e-4, "s", "sampling period of the position sensor"),
        Var("t_phase_s", P, 2.5e-4, "s", "instant of the first sample (the grid is t_phase_s + k T_sample_s)"),
        Var("x_crash_mm", P, 100.0, "mm", "crash limit: beyond |x| the plant ends the simulation"),
        Var("h_int_s", P, 1e-5, "s", "RK4 substep of the Co-Simulation interface", cs_only=True),
        Var("F_cmd_N", I, 0.0, "N", "force command to the amplifier"),
        Var("x_m", X, 0.0, "m", "position", nominal=1e-3),
        Var("v_m_s", X, 0.0, "m/s", "velocity", nominal=1e-2),
        Var("F_N", X, 0.0, "N", "motor force (after the amplifier lag)", nominal=1.0),
        Var("der(x_m)", D, unit="m/s", derivative_of="x_m"),
        Var("der(v_m_s)", D, unit="m/s2", derivative_of="v_m_s"),
        Var("der(F_N)", D, unit="N/s", derivative_of="F_N"),
        Var("x_meas_mm", O, unit="mm", description="sampled position, held between samples", discrete=True),
        Var("x_mm", O, unit="mm", description="true position"),
        Var("v_mm_s", O, unit="mm/s", description="velocity"),
        Var("mode", O, description="friction mode: 0 stuck, +1 sliding forward, -1 sliding backward",
            discrete=True),
        Var("k_sample", L, description="index of the next sensor sample", discrete=True),
        Var("z_slide", Z, unit="m/s", description="event indicator: s v while sliding"),
        Var("z_break_pos", Z, unit="N", description="event indicator: F_static_N - F while stuck"),
        Var("z_break_neg", Z, unit="N", description="event indicator: F_static_N + F while stuck"),
    ),
)

PLANTS = {p.id: p for p in (STIFF, STICK_SLIP)}

# The roles of the loop for each plant (wafer-fmu simulate --map): the controller's
# current [A] becomes mA or N, the plant's millimetres become metres.
MAPS = {
    "StiffStage": {"current": "i_cmd_mA*1000", "position_measured": "x_mm*0.001", "position": "x_mm*0.001"},
    "StickSlipStage": {"current": "F_cmd_N*33.2554", "position_measured": "x_meas_mm*0.001",
                       "position": "x_mm*0.001"},
}


def map_args(plant_id: str) -> list[str]:
    return [a for role, target in MAPS[plant_id].items() for a in ("--map", f"{role}={target}")]


# Base units of the units used (FMI UnitDefinitions).
UNITS = {
    "kg": dict(kg=1), "s": dict(s=1), "Hz": dict(s=-1), "m": dict(m=1), "mm": dict(m=1, factor=1e-3),
    "m/s": dict(m=1, s=-1), "mm/s": dict(m=1, s=-1, factor=1e-3), "m/s2": dict(m=1, s=-2),
    "N": dict(kg=1, m=1, s=-2), "N/s": dict(kg=1, m=1, s=-3), "N.s/m": dict(kg=1, s=-1),
    "N/A": dict(kg=1, m=1, s=-2, A=-1), "mA": dict(A=1, factor=1e-3),
}


def _in(plant: Plant, kind: str) -> list[Var]:
    return [v for v in plant.variables if not (v.cs_only and kind in ME_KINDS)]


def _c_name(name: str) -> str:
    return name.replace("der(", "der_").replace(")", "").replace(".", "_")


def vars_header(plant: Plant) -> str:
    """plant_vars.h: the value references, kinds and start values of the table."""
    kinds = {P: "KIND_PARAMETER", I: "KIND_INPUT", X: "KIND_STATE", D: "KIND_DERIVATIVE", T: "KIND_TIME"}
    vs = plant.variables
    states = plant.states
    ders = [next(d for d in vs if d.derivative_of == s.name) for s in states]
    ind = plant.indicators
    lines = [
        f"/* Written by tests/python/foreign_plants.py from the table of {plant.id}. */",
        "#ifndef PLANT_VARS_H", "#define PLANT_VARS_H",
        f'#define MODEL_IDENTIFIER_STR "{plant.id}"',
        f'#define INSTANTIATION_TOKEN "{plant.token}"',
        f"#define NV {len(vs)}", f"#define NX {len(states)}", f"#define NZ {len(ind)}",
        f"#define CS_STEP_VR {plant.vr('h_int_s')}",
    ]
    lines += [f"#define VR_{_c_name(v.name)} {i}" for i, v in enumerate(vs)]
    lines.append("static const char *const VAR_NAME[NV] = {" + ", ".join(f'"{v.name}"' for v in vs) + "};")
    lines.append("static const int VAR_KIND[NV] = {" + ", ".join(kinds.get(v.kind, "KIND_CALCULATED") for v in vs)
                 + "};")
    lines.append("static const double VAR_START[NV] = {" + ", ".join(repr(float(v.start or 0.0)) for v in vs) + "};")
    lines.append("static const int STATE_VR[NX] = {" + ", ".join(str(plant.vr(s.name)) for s in states) + "};")
    lines.append("static const int DER_VR[NX] = {" + ", ".join(str(plant.vr(d.name)) for d in ders) + "};")
    lines.append("static const double STATE_NOMINAL[NX] = {" + ", ".join(repr(s.nominal) for s in states) + "};")
    lines.append("static const int INDICATOR_VR[NZ + 1] = {" + ", ".join(
        [str(plant.vr(z.name)) for z in ind] + ["0"]) + "};")
    lines.append("#endif")
    return "\n".join(lines) + "\n"


def _attrs(**kw) -> str:
    return "".join(f" {k}={quoteattr(str(v))}" for k, v in kw.items() if v is not None)


def _num(x: float) -> str:
    return repr(float(x))


def _causality(v: Var) -> tuple[str, str, str | None]:
    """(causality, variability, initial) of a variable."""
    if v.kind == P:
        return "parameter", "fixed", "exact"
    if v.kind == I:
        return "input", "continuous", None
    if v.kind == T:
        return "independent", "continuous", None
    if v.kind == X:
        return "local", "continuous", "exact"
    if v.kind == O:
        return "output", "discrete" if v.discrete else "continuous", "calculated"
    return "local", "discrete" if v.discrete else "continuous", "calculated"


def _unit_definitions(vs: list[Var]) -> str:
    used = sorted({v.unit for v in vs if v.unit})
    out = ["  <UnitDefinitions>"]
    for u in used:
        base = dict(UNITS[u])
        factor = base.pop("factor", None)
        out.append(f"    <Unit{_attrs(name=u)}><BaseUnit{_attrs(**base, factor=factor)}/></Unit>")
    out.append("  </UnitDefinitions>")
    return "\n".join(out)


def model_description(plant: Plant, kind: str) -> str:
    """modelDescription.xml of one archive kind, from the plant's table."""
    vs = _in(plant, kind)
    me = kind in ME_KINDS
    head = '<?xml version="1.0" encoding="UTF-8"?>\n'
    common = dict(modelName=plant.id, description=plant.description, author="stage design team",
                  generationTool="tests/python/foreign_plants.py", variableNamingConvention="structured")
    if kind in ("me2", "cs2"):
        index = {v.name: i + 1 for i, v in enumerate(vs)}
        n_ind = len(plant.indicators) if me else None
        root = (f"<fmiModelDescription{_attrs(fmiVersion='2.0', guid=plant.token, **common)}"
                f"{_attrs(numberOfEventIndicators=n_ind) if me else ''}>")
        if me:
            iface = (f"  <ModelExchange{_attrs(modelIdentifier=plant.id)}"
                     f"{_attrs(completedIntegratorStepNotNeeded=str(not plant.needs_completed_integrator_step).lower())}/>")
        else:
            iface = (f"  <CoSimulation{_attrs(modelIdentifier=plant.id, canHandleVariableCommunicationStepSize='true')}/>")
        body = [head + root, iface, _unit_definitions(vs),
                f"  <DefaultExperiment{_attrs(startTime='0.0', stopTime=_num(plant.stop_time))}/>",
                "  <ModelVariables>"]
        for v in vs:
            caus, var, init = _causality(v)
            real = _attrs(start=_num(v.start) if v.start is not None and init != "calculated" else None, unit=v.unit,
                          nominal=_num(v.nominal) if v.nominal else None,
                          derivative=index[v.derivative_of] if v.derivative_of and me else None)
            body.append(f"    <ScalarVariable{_attrs(name=v.name, valueReference=plant.vr(v.name), causality=caus, variability=var, initial=init, description=v.description or None)}>"
                        f"<Real{real}/></ScalarVariable>")
        body.append("  </ModelVariables>")
        outputs = [v for v in vs if v.kind == O]
        ders = [v for v in vs if v.kind == D] if me else []
        initial = sorted(outputs + ders, key=lambda v: index[v.name])
        body.append("  <ModelStructure>")
        body.append("    <Outputs>" + "".join(f'<Unknown index="{index[v.name]}"/>' for v in outputs) + "</Outputs>")
        if me:
            body.append("    <Derivatives>" + "".join(f'<Unknown index="{index[v.name]}"/>' for v in ders)
                        + "</Derivatives>")
        body.append("    <InitialUnknowns>" + "".join(f'<Unknown index="{index[v.name]}"/>' for v in initial)
                    + "</InitialUnknowns>")
        body.append("  </ModelStructure>")
        body.append("</fmiModelDescription>")
        return "\n".join(body) + "\n"

    # FMI 3.0
    root = f"<fmiModelDescription{_attrs(fmiVersion='3.0', instantiationToken=plant.token, **common)}>"
    if me:
        iface = (f"  <ModelExchange{_attrs(modelIdentifier=plant.id)}"
                 f"{_attrs(needsCompletedIntegratorStep=str(plant.needs_completed_integrator_step).lower())}/>")
    else:
        iface = (f"  <CoSimulation{_attrs(modelIdentifier=plant.id, canHandleVariableCommunicationStepSize='true', hasEventMode='false')}/>")
    body = [head + root, iface, _unit_definitions(vs),
            f"  <DefaultExperiment{_attrs(startTime='0.0', stopTime=_num(plant.stop_time))}/>",
            "  <ModelVariables>"]
    for v in vs:
        caus, var, init = _causality(v)
        body.append(f"    <Float64{_attrs(name=v.name, valueReference=plant.vr(v.name), causality=caus, variability=var, initial=init, description=v.description or None, unit=v.unit, nominal=_num(v.nominal) if v.nominal else None, start=_num(v.start) if v.start is not None and init != 'calculated' else None, derivative=plant.vr(v.derivative_of) if v.derivative_of and me else None)}/>")
    body.append("  </ModelVariables>")
    body.append("  <ModelStructure>")
    outputs = [v for v in vs if v.kind == O]
    ders = [v for v in vs if v.kind == D] if me else []
    body += [f'    <Output valueReference="{plant.vr(v.name)}"/>' for v in outputs]
    body += [f'    <ContinuousStateDerivative valueReference="{plant.vr(v.name)}"/>' for v in ders]
    body += [f'    <InitialUnknown valueReference="{plant.vr(v.name)}"/>' for v in outputs + ders]
    if me:
        body += [f'    <EventIndicator valueReference="{plant.vr(v.name)}"/>' for v in plant.indicators]
    body.append("  </ModelStructure>")
    body.append("</fmiModelDescription>")
    return "\n".join(body) + "\n"


# --------------------------------------------------------------------------------------
# Building
# --------------------------------------------------------------------------------------

PLATFORM = {"2": "linux64", "3": "x86_64-linux"}


def compile_plant(plant: Plant, kind: str, work: Path, defines: tuple[str, ...] = ()) -> Path:
    """The shared library of one kind (gcc -O2 -shared -fPIC against fmpy's headers), with
    the preprocessor `defines` (``NAME=VALUE``)."""
    version = kind[-1]
    work.mkdir(parents=True, exist_ok=True)
    (work / "plant_vars.h").write_text(vars_header(plant))
    so = work / f"{plant.id}.so"
    cmd = ["gcc", "-O2", "-shared", "-fPIC", "-std=gnu11", "-Wall", "-Wextra", "-fvisibility=hidden",
           f"-I{work}", f"-I{SOURCES}", f"-I{fmi_headers()}"]
    if kind.startswith("cs"):
        cmd.append("-DWITH_CO_SIMULATION")
    cmd += [f"-D{d}" for d in defines]
    cmd += [str(SOURCES / f"fmi{version}_glue.c"), str(SOURCES / "core.c"), str(SOURCES / plant.source),
            "-o", str(so), "-lm"]
    p = subprocess.run(cmd, capture_output=True, text=True)
    assert p.returncode == 0, f"{' '.join(cmd)}\n{p.stderr}"
    assert not p.stderr.strip(), f"warnings compiling {plant.id} ({kind}):\n{p.stderr}"
    return so


def build(plant_id: str, kind: str, out: Path, binary: bool = True, segfault_above_zeta: float | None = None) -> Path:
    """Builds ``out/<kind>/<id>.fmu``; ``binary=False`` leaves the shared library out (a
    broken archive for the tests of refused plants). ``segfault_above_zeta`` (StiffStage): a
    binary that writes through a NULL pointer (SIGSEGV) when its ``zeta_flex`` is above that
    value, as a plant the project did not build may crash (``out/<kind>-segfault/``)."""
    plant = PLANTS[plant_id]
    assert kind in KINDS, kind
    out = Path(out)
    defines = () if segfault_above_zeta is None else (f"SEGFAULT_ABOVE_ZETA={segfault_above_zeta!r}",)
    tag = "" if segfault_above_zeta is None else "-segfault"
    so = compile_plant(plant, kind, out / "build" / f"{plant_id}_{kind}{tag}", defines)
    fmu = out / f"{kind}{tag}" / f"{plant_id}.fmu"
    if not binary:
        fmu = out / f"{kind}-nobinary" / f"{plant_id}.fmu"
    fmu.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", model_description(plant, kind))
        if binary:
            z.write(so, f"binaries/{PLATFORM[kind[-1]]}/{plant_id}.so")
    return fmu


def build_all(out: Path) -> dict[tuple[str, str], Path]:
    """Every plant in every kind: {(plant id, kind): archive}."""
    return {(p, k): build(p, k, out) for p in PLANTS for k in KINDS}


# --------------------------------------------------------------------------------------
# References: the same equations, integrated by scipy's Radau
# --------------------------------------------------------------------------------------


class PlantTerminated(Exception):
    """The plant ended the simulation (StickSlipStage beyond its crash limit)."""

    def __init__(self, time: float, message: str):
        super().__init__(message)
        self.time = time


def _radau(fun, jac, t0, t1, y0, atol, events=None):
    sol = solve_ivp(fun, (t0, t1), y0, method="Radau", rtol=RTOL, atol=atol, jac=jac, events=events)
    assert sol.success, sol.message
    return sol


class StiffReference:
    """StiffStage's equations, linear: y' = A y + B i_cmd_mA with y = (x, v, x_flex, v_flex, F)."""

    outputs = ("x_mm", "x_flex_mm")

    def __init__(self, **params):
        p = {**STIFF.defaults(), **params}
        m1, m2 = p["m_carriage_kg"], p["m_flex_kg"]
        w = 2 * math.pi * p["f_flex_Hz"]
        mu = m1 * m2 / (m1 + m2)
        k, d, c = mu * w * w, 2 * p["zeta_flex"] * w * mu, p["c_visc_Ns_per_m"]
        self.A = np.array([
            [0, 1, 0, 0, 0],
            [-k / m1, -(c + d) / m1, k / m1, d / m1, 1 / m1],
            [0, 0, 0, 1, 0],
            [k / m2, d / m2, -k / m2, -d / m2, 0],
            [0, 0, 0, 0, -1 / p["tau_amp_s"]],
        ])
        self.B = np.array([0, 0, 0, 0, p["kf_N_per_A"] * 1e-3 / p["tau_amp_s"]])
        self.atol = RTOL * np.array([s.nominal for s in STIFF.states])
        self.y = np.zeros(5)
        self.t = 0.0

    def step(self, t: float, h: float, u: float) -> None:
        b = self.B * u
        sol = _radau(lambda _t, y: self.A @ y + b, lambda _t, y: self.A, t, t + h, self.y, self.atol)
        self.y, self.t = sol.y[:, -1], t + h

    def read(self) -> dict[str, float]:
        return {"x_mm": 1e3 * self.y[0], "x_flex_mm": 1e3 * self.y[2]}


class StickSlipReference:
    """StickSlipStage's equations and events; y = (x, v, F), the mode s in {-1, 0, +1}."""

    outputs = ("x_meas_mm", "x_mm", "v_mm_s", "mode")

    def __init__(self, **params):
        self.p = p = {**STICK_SLIP.defaults(), **params}
        self.atol = RTOL * np.array([s.nominal for s in STICK_SLIP.states])
        self.y = np.zeros(3)
        self.t = 0.0
        self.mode = self._from_rest(0.0)
        self.k = 0
        self.x_meas_mm = 0.0
        self.next_sample = p["t_phase_s"]
        self.events: list[tuple[float, str]] = []  # (time, what) of every mode switch
        if self.next_sample <= 1e-12:
            self._sample()

    def _sample(self) -> None:
        self.x_meas_mm = 1e3 * self.y[0]
        self.k += 1
        self.next_sample = self.p["t_phase_s"] + self.k * self.p["T_sample_s"]

    def _from_rest(self, F: float) -> int:
        fs = self.p["F_static_N"]
        return 1 if F >= fs else -1 if F <= -fs else 0

    def _fun(self, s: int, u: float):
        p = self.p
        m, c, fc, tau = p["m_kg"], p["c_visc_Ns_per_m"], p["F_coulomb_N"], p["tau_amp_s"]
        if s:
            A = np.array([[0, 1, 0], [0, -c / m, 1 / m], [0, 0, -1 / tau]])
            b = np.array([0, -fc * s / m, u / tau])
        else:
            A = np.array([[0, 0, 0], [0, 0, 0], [0, 0, -1 / tau]])
            b = np.array([0, 0, u / tau])
        return (lambda _t, y: A @ y + b), (lambda _t, y: A)

    def _events(self, s: int):
        """The mode's own events, then the two crash limits."""
        fs, crash = self.p["F_static_N"], self.p["x_crash_mm"] * 1e-3
        if s:
            ev = [lambda _t, y: s * y[1]]
        else:
            ev = [lambda _t, y: fs - y[2], lambda _t, y: fs + y[2]]
        ev += [lambda _t, y: crash - y[0], lambda _t, y: crash + y[0]]
        for e in ev:
            e.terminal, e.direction = True, -1
        return ev

    def step(self, t: float, h: float, u: float) -> None:
        t_end = t + h
        tc = t
        while tc < t_end:
            # A sample on t_end (within 1e-12 s, as the C code's TIME_EVENT_EPS) is taken
            # at t_end: the readings at t_end are after it.
            sample = self.next_sample <= t_end + 1e-12
            seg_end = min(self.next_sample, t_end) if sample else t_end
            if seg_end <= tc:  # a sample due now (right after an event at its instant)
                self._sample()
                continue
            fun, jac = self._fun(self.mode, u)
            sol = _radau(fun, jac, tc, seg_end, self.y, self.atol, events=self._events(self.mode))
            fired = [i for i, te in enumerate(sol.t_events) if len(te)]
            if sol.status == 1 and fired:
                i = fired[0]
                tc, y = float(sol.t_events[i][0]), sol.y_events[i][0].copy()
                if i >= len(sol.t_events) - 2:
                    self.y, self.t = y, tc
                    raise PlantTerminated(tc, f"x = {1e3 * y[0]} mm: beyond the crash limit at t = {tc} s")
                before = self.mode
                if self.mode:  # the velocity reached zero
                    y[1] = 0.0
                    self.mode = self._from_rest(y[2])
                else:          # the force broke the stiction
                    self.mode = 1 if i == 0 else -1
                self.y = y
                self.events.append((tc, f"{before:+d} -> {self.mode:+d}"))
            else:
                self.y, tc = sol.y[:, -1], seg_end
                if sample:
                    self._sample()
        self.t = t_end

    def read(self) -> dict[str, float]:
        return {"x_meas_mm": self.x_meas_mm, "x_mm": 1e3 * self.y[0], "v_mm_s": 1e3 * self.y[1],
                "mode": float(self.mode)}


REFERENCES = {"StiffStage": StiffReference, "StickSlipStage": StickSlipReference}


def open_loop(plant_id: str, breaks, values, t_out, params=None) -> dict[str, np.ndarray]:
    """The reference's outputs at the times ``t_out`` (sorted, from 0) for the input
    ``values[j]`` held on ``[breaks[j], breaks[j+1])`` (``breaks[0] = 0``; the last value
    held to the end)."""
    ref = REFERENCES[plant_id](**(params or {}))
    t_out = np.asarray(t_out, dtype=float)
    grid = np.unique(np.concatenate([t_out, np.asarray(breaks, dtype=float)]))
    rows = {}
    t = 0.0
    for tn in grid:
        if tn > t:
            j = int(np.searchsorted(breaks, t, side="right")) - 1
            ref.step(t, tn - t, values[j])
            t = tn
        rows[tn] = ref.read()
    return {name: np.array([rows[tn][name] for tn in t_out]) for name in ref.outputs}


def piecewise_input(name: str, breaks, values, stop: float) -> np.ndarray:
    """The same input as fmpy's structured array (repeated times mark the steps)."""
    rows = [(0.0, values[0])]
    for b, v_prev, v in zip(breaks[1:], values[:-1], values[1:]):
        rows += [(b, v_prev), (b, v)]
    rows.append((stop, values[-1]))
    return np.array(rows, dtype=[("time", float), (name, float)])


# --------------------------------------------------------------------------------------
# The reference closed loop
# --------------------------------------------------------------------------------------

COLUMNS = ("time", "reference", "measured", "position", "error", "true_error", "current")


def port(target: str) -> tuple[str, float]:
    name, _, factor = target.partition("*")
    return name, float(factor) if factor else 1.0


def reference_loop(fmus: dict[str, Path], plant_id: str, algorithm: str, stop: float, step: float = 1e-3,
                   plant_params: dict | None = None) -> dict[str, np.ndarray]:
    """The project's trajectory and controller (FMU2Slave) around the reference plant, in
    exactly the scheme of ``python/wafer_fmu/loop.py``: at t_n = n h read every output,
    record, set the inputs from the outputs at t_n (Jacobi), step everything to t_n + h.
    The mapping is MAPS[plant_id]; the result is in SI units, as ``simulate --csv``."""
    from conftest import Slave  # the test suite's FMU2Slave wrapper

    ports = {role: port(t) for role, t in MAPS[plant_id].items()}
    ref = REFERENCES[plant_id](**(plant_params or {}))
    traj = Slave.open(fmus["ScanTrajectory"], "trajectory")
    ctrl = Slave.open(fmus["WaferStageController"], "controller")
    try:
        ctrl.set("algorithm", algorithm)
        n_steps = int(round(stop / step))
        for s in (traj, ctrl):
            s.initialize(n_steps * step)
        r_vr = [traj.vr(n) for n in ("position", "velocity", "acceleration")]
        c_in = [ctrl.vr(n) for n in ("position_measured", "reference_position", "reference_velocity",
                                     "reference_acceleration")]
        u_vr = [ctrl.vr("current")]
        rows = np.empty((n_steps + 1, len(COLUMNS)))
        for n in range(n_steps + 1):
            t = n * step
            r = traj.read(r_vr)
            out = ref.read()
            y = out[ports["position_measured"][0]] * ports["position_measured"][1]
            x = out[ports["position"][0]] * ports["position"][1]
            u = ctrl.read(u_vr)[0]
            rows[n] = (t, r[0], y, x, y - r[0], x - r[0], u)
            if n == n_steps:
                break
            ctrl.write(c_in, [y, r[0], r[1], r[2]])
            traj.step(t, step)
            ctrl.step(t, step)
            ref.step(t, step, u * ports["current"][1])
    finally:
        for s in (traj, ctrl):
            s.close()
    return {name: rows[:, i] for i, name in enumerate(COLUMNS)}


def temporary_build() -> tuple[Path, dict[tuple[str, str], Path]]:
    """Builds every archive into a fresh temporary folder (for scripts outside pytest)."""
    d = Path(tempfile.mkdtemp(prefix="foreign-plants-"))
    return d, build_all(d)


if __name__ == "__main__":
    import sys

    out = Path(sys.argv[1] if len(sys.argv) > 1 else "target/foreign-plants")
    if out.exists():
        shutil.rmtree(out)
    for (p, k), f in build_all(out).items():
        print(f"{k}  {f}")
