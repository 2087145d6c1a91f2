"""The sweep spec: a TOML file, validated against the FMU's modelDescription, expanded into runs.

Format (every key optional except ``[parameters]`` or ``noise_seeds``)::

    fmu = "dist/WaferStageTestbed.fmu"   # relative to the current directory
    controllers = ["PID", "SMC", "FOSTA", "ANN-FSA"]   # default: all four (ANN_FSA also accepted)
    stop_time = 6.796        # s; a number or "duration" (the trajectory's own, per run);
                             # default: the FMU's default experiment, or "duration" when a
                             # trajectory.* parameter is set
    samples = 1              # Monte-Carlo samples (needs a uniform/normal parameter or
                             # noise_seeds = "random")
    seed = 0                 # sampling seed
    noise_seeds = [1, 2, 3]  # plant.noise_seed values (a grid dimension) or "random"
    run_timeout = 300        # s: the time limit of one run (then recorded as failed)

    [parameters]             # what varies: exactly one of the four per parameter
    delta_A = { linspace = [-0.5, 0.5, 11] }
    delta_B = { values = [-0.5, 0.0, 0.5] }
    "plant.mass" = { uniform = [9.0, 11.0] }
    "plant.coulomb_friction" = { normal = [0.2, 0.02] }

    [fixed]                  # overrides that hold for every run
    "plant.disturbance_amplitude" = 0.03

    [plot]
    heatmap = ["delta_A", "delta_B"]   # the two parameters of sweep_heatmap.png

Names are the FMU's parameters (``trajectory.*``, ``plant.*``, ``controller.*``, ``step``,
``divergence_limit``) and the derived ``delta_A``, ``delta_B``:
plant.viscous_friction = -A_bar (1 + delta_A) M, plant.force_constant = B_bar (1 + delta_B) M
with A_bar = -1.092, B_bar = 3.9124 and M = plant.mass of the run. Dotted names may be quoted
(``"plant.mass" = ...``) or written as sub-tables (``[parameters.plant]`` ``mass = ...``).

Runs are the product controllers x grid values (in spec order, the last varying fastest)
x noise seeds x samples, numbered from 0 in that order. Sample k of a random parameter is the
same for every controller and grid point (common random numbers); each random parameter has
its own stream seeded by (seed, crc32(name)), so adding a parameter does not change the
others' draws.
"""

from __future__ import annotations

import difflib
import math
import tomllib
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

# The nominal model of the controllers (paper): p'' = A_bar p' + B_bar u.
A_BAR = -1.092
B_BAR = 3.9124

DEFAULT_FMU = "dist/WaferStageTestbed.fmu"


def default_fmu() -> Path:
    """The testbed of a spec without ``fmu``: ``dist/WaferStageTestbed.fmu`` when it is there,
    else the installed package's own archive (``wafer_fmu.archive("WaferStageTestbed")``)."""
    path = Path(DEFAULT_FMU)
    if path.is_file():
        return path
    try:
        from wafer_fmu import archive

        return archive("WaferStageTestbed")
    except ImportError:  # the source folder without the built extension
        return path

# Spec name -> (FMU enumeration item, display name in the CSV and the figures).
CONTROLLERS = {
    "PID": ("PID", "PID"),
    "SMC": ("SMC", "SMC"),
    "FOSTA": ("FOSTA", "FOSTA"),
    "ANN-FSA": ("ANN_FSA", "ANN-FSA"),
    "ANN_FSA": ("ANN_FSA", "ANN-FSA"),
}
ALGORITHM_VAR = "controller.algorithm"
NOISE_SEED_VAR = "plant.noise_seed"
MASS_VAR = "plant.mass"

# Derived parameter -> (FMU parameter, coefficient c of value = c (1 + delta) M, description).
DERIVED = {
    "delta_A": ("plant.viscous_friction", -A_BAR, "Kv = -A_bar (1 + delta_A) M"),
    "delta_B": ("plant.force_constant", B_BAR, "Ke = B_bar (1 + delta_B) M"),
}

TOP_KEYS = ("fmu", "controllers", "stop_time", "samples", "seed", "noise_seeds", "parameters", "fixed", "plot", "description",
            "run_timeout")
DEFAULT_RUN_TIMEOUT = 300.0  # s: a run that takes longer is stopped and recorded as failed
DIST_KEYS = ("values", "linspace", "uniform", "normal")
PLOT_KEYS = ("heatmap",)
OUTPUTS = ("rms_error", "peak_error", "current_rms", "diverged")


class SpecError(ValueError):
    """An invalid spec; the message names the offending key and the valid choices."""


@dataclass(frozen=True)
class Var:
    """What the sweep needs to know of one settable variable."""

    name: str
    type: str  # Real, Integer, Boolean, Enumeration, String
    unit: str
    min: float | None
    max: float | None
    start: Any
    items: tuple = ()  # Enumeration item names, in value order 1..n


@dataclass(frozen=True)
class Dimension:
    """A varied parameter: a grid (values) or a distribution (uniform, normal)."""

    name: str
    kind: str  # "grid", "uniform", "normal"
    values: tuple = ()  # grid values
    args: tuple = ()  # (lo, hi) or (mean, std)


@dataclass(frozen=True)
class Run:
    """One closed-loop scan. ``params`` are the varied values (spec names, CSV columns),
    ``derived`` the FMU values of varied delta_A/delta_B, ``start_values`` everything the
    FMU is given."""

    index: int
    controller: str
    params: dict
    derived: dict
    seed: int
    start_values: dict
    stop_time: float | str


@dataclass
class Study:
    path: Path | None
    fmu: Path
    model_name: str
    controllers: list  # [(display name, enumeration value)]
    grid: list  # [Dimension]
    random: list  # [Dimension]
    fixed: dict  # spec name -> value (deltas not yet mapped)
    noise_seeds: list | str | None
    samples: int
    seed: int
    stop_time: float | str
    heatmap: tuple | None
    vars: dict = field(repr=False, default_factory=dict)  # name -> Var
    description: str = ""
    outputs: tuple = OUTPUTS
    run_timeout: float = DEFAULT_RUN_TIMEOUT  # s per run; not part of the results

    #: What runs the scans: "testbed" (the testbed FMU, one doStep per scan) or "loop" (the
    #: native master on the trajectory, controller and a plant of one's own:
    #: :class:`wafer_sweep.loop_study.LoopStudy`).
    kind: ClassVar[str] = "testbed"
    #: The result columns of sweep.csv after ``status``, before ``message``.
    metric_columns: ClassVar[tuple] = ("rms_error", "peak_error", "current_rms", "diverged_at")
    #: Whether sweep.csv has a ``seed`` column (the plant's noise seed).
    seed_column: ClassVar[bool] = True

    def archive_bytes(self) -> bytes:
        """What the workers get installed: the testbed archive's bytes."""
        return Path(self.fmu).read_bytes()

    def bed(self) -> dict | None:
        """What a worker's FMU child runs besides the archive (None: the testbed)."""
        return None

    def identity_extra(self) -> dict:
        """What a partial sweep.csv was written for, besides study_identity's keys."""
        return {}

    def what(self) -> str:
        """The archive the runs go through, in words."""
        return f"FMU {self.fmu}"

    # -- derived views -------------------------------------------------------------------

    @property
    def varied(self) -> list[str]:
        """Varied parameter names in spec order: the CSV's parameter columns."""
        return [d.name for d in self.grid] + [d.name for d in self.random]

    @property
    def derived_columns(self) -> list[str]:
        return [DERIVED[n][0] for n in self.varied if n in DERIVED]

    @property
    def n_runs(self) -> int:
        n = len(self.controllers) * self.samples
        for d in self.grid:
            n *= len(d.values)
        if isinstance(self.noise_seeds, list):
            n *= len(self.noise_seeds)
        return n

    def unit(self, name: str) -> str:
        if name in DERIVED:
            return "-"
        v = self.vars.get(name)
        return (v.unit or "-") if v else "-"

    def label(self, name: str) -> str:
        """Axis label with the unit."""
        if name in DERIVED:
            return f"{name} [-]  ({DERIVED[name][2]})"
        return f"{name} [{self.unit(name)}]"

    def default_seed(self) -> int:
        if NOISE_SEED_VAR in self.fixed:
            return int(self.fixed[NOISE_SEED_VAR])
        return int(self.vars[NOISE_SEED_VAR].start)

    # -- expansion -----------------------------------------------------------------------

    def draws(self) -> dict[str, list]:
        """The Monte-Carlo draws: name -> `samples` values (and "noise_seed" when random)."""
        out = {}
        for d in self.random:
            rng = np.random.default_rng([self.seed, zlib.crc32(d.name.encode())])
            if d.kind == "uniform":
                x = rng.uniform(d.args[0], d.args[1], self.samples)
            else:
                x = rng.normal(d.args[0], d.args[1], self.samples)
            out[d.name] = [float(v) for v in x]
        if self.noise_seeds == "random":
            rng = np.random.default_rng([self.seed, zlib.crc32(b"noise_seed")])
            v = self.vars[NOISE_SEED_VAR]
            hi = int(v.max) if v.max is not None else 2**31 - 1
            lo = int(v.min) if v.min is not None else 0
            out["noise_seed"] = [int(s) for s in rng.integers(lo, hi, self.samples, endpoint=True)]
        return out

    def runs(self) -> list[Run]:
        draws = self.draws()
        seeds = self.noise_seeds if isinstance(self.noise_seeds, list) else [None]
        grid_points = [()]
        for d in self.grid:
            grid_points = [p + (v,) for p in grid_points for v in d.values]
        runs = []
        for ctrl_name, ctrl_value in self.controllers:
            for point in grid_points:
                for seed in seeds:
                    for k in range(self.samples):
                        params = {d.name: v for d, v in zip(self.grid, point)}
                        for d in self.random:
                            params[d.name] = draws[d.name][k]
                        if self.noise_seeds == "random":
                            s = draws["noise_seed"][k]
                        elif seed is not None:
                            s = int(seed)
                        else:
                            s = self.default_seed()
                        sv, derived = self._start_values(params, ctrl_value, s)
                        runs.append(Run(len(runs), ctrl_name, params, derived, s, sv, self.stop_time))
        return runs

    def _start_values(self, params: dict, algorithm: int, seed: int) -> tuple[dict, dict]:
        values = dict(self.fixed)
        values.update(params)
        sv = {k: v for k, v in values.items() if k not in DERIVED}
        mass = float(sv.get(MASS_VAR, self.vars[MASS_VAR].start))
        derived = {}
        for name, (target, coeff, _) in DERIVED.items():
            if name in values:
                x = coeff * (1.0 + float(values[name])) * mass
                sv[target] = x
                if name in params:
                    derived[target] = x
        sv[ALGORITHM_VAR] = algorithm
        sv[NOISE_SEED_VAR] = seed
        return sv, derived


# --------------------------------------------------------------------------------------
# Reading and validation
# --------------------------------------------------------------------------------------


#: FMI 3.0's type names -> the sweep's (FMI 2.0's).
_TYPES = {"Float64": "Real", "Float32": "Real", **{t: "Integer" for t in (
    "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64")}}


def model_vars(md, prefix: str = "") -> dict[str, Var]:
    """The settable variables (causality parameter) of a model description of FMI 2.0 or
    3.0, named ``prefix.NAME`` when a prefix is given, their types as the sweep checks them
    (FMI 3.0's Float64 a Real, its Int32 an Integer, ...)."""
    out = {}
    for v in md.modelVariables:
        if v.causality != "parameter":
            continue
        kind = _TYPES.get(v.type, v.type)
        items = ()
        if v.type == "Enumeration" and v.declaredType is not None:
            items = tuple(i.name for i in sorted(v.declaredType.items, key=lambda i: int(i.value)))
        start = v.start
        if kind == "Real":
            start = float(start)
        elif kind in ("Integer", "Enumeration"):
            start = int(start)
        elif kind == "Boolean":
            start = str(start).lower() in ("true", "1")
        unit = v.unit or (v.declaredType.unit if v.declaredType is not None and getattr(v.declaredType, "unit", None) else "")
        num = (lambda x: None if x in (None, "") else float(x))
        name = f"{prefix}.{v.name}" if prefix else v.name
        out[name] = Var(name, kind, unit or "", num(v.min), num(v.max), start, items)
    return out


def _choices(names) -> str:
    return ", ".join(names)


def _unknown(section: str, name: str, valid: list[str]) -> SpecError:
    close = difflib.get_close_matches(name, valid, n=3, cutoff=0.6)
    hint = f" (did you mean {', '.join(repr(c) for c in close)}?)" if close else ""
    return SpecError(f"{section}: unknown parameter {name!r}{hint}; valid parameters: {_choices(valid)}")


def _fmt_range(v: Var) -> str:
    lo = "-inf" if v.min is None else f"{v.min:g}"
    hi = "inf" if v.max is None else f"{v.max:g}"
    return f"[{lo}, {hi}]{' ' + v.unit if v.unit else ''}"


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _coerce(where: str, name: str, value, var: Var | None):
    """A value of the variable's type (deltas: float)."""
    if var is None or var.type == "Real":
        if not _is_number(value) or not math.isfinite(float(value)):
            raise SpecError(f"{where}: {name} = {value!r} is not a finite number")
        return float(value)
    if var.type == "Integer":
        if isinstance(value, bool) or not (isinstance(value, int) or (isinstance(value, float) and value.is_integer())):
            raise SpecError(f"{where}: {name} = {value!r} is not an integer ({name} is an Integer parameter)")
        return int(value)
    if var.type == "Boolean":
        if not isinstance(value, bool):
            raise SpecError(f"{where}: {name} = {value!r} is not a Boolean (true or false)")
        return value
    if var.type == "Enumeration":
        if isinstance(value, str):
            if value not in var.items:
                raise SpecError(f"{where}: {name} = {value!r} is none of {_choices(var.items)}")
            return var.items.index(value) + 1
        if isinstance(value, int) and not isinstance(value, bool) and 1 <= value <= len(var.items):
            return value
        raise SpecError(f"{where}: {name} = {value!r} is none of {_choices(var.items)} (or 1..{len(var.items)})")
    raise SpecError(f"{where}: {name} has type {var.type}, which the sweep cannot set")


def _check_range(where: str, name: str, value, var: Var) -> None:
    if var.type not in ("Real", "Integer") or not _is_number(value):
        return
    if (var.min is not None and value < var.min) or (var.max is not None and value > var.max):
        raise SpecError(f"{where}: {name} = {value!r} is outside its valid range {_fmt_range(var)}")


def _delta_range(name: str, var: Var, mass: float) -> tuple[float, float]:
    coeff = DERIVED[name][1]
    lo = -math.inf if var.min is None else var.min / (coeff * mass) - 1.0
    hi = math.inf if var.max is None else var.max / (coeff * mass) - 1.0
    return lo, hi


def _flatten(table: dict, prefix: str, known, leaf) -> list[tuple[str, Any]]:
    """[(dotted name, value)] of a TOML table whose dotted keys may have become sub-tables:
    a key that is a known name is a leaf; an unknown key holding a table is descended."""
    out = []
    for key, value in table.items():
        name = f"{prefix}{key}"
        if name in known or not isinstance(value, dict) or leaf(value):
            out.append((name, value))
        else:
            out.extend(_flatten(value, name + ".", known, leaf))
    return out


def _int_key(spec: dict, key: str, default: int, minimum: int) -> int:
    value = spec.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise SpecError(f"{key} = {value!r}: expected an integer >= {minimum}")
    return value


def _dimension(name: str, table, var: Var | None) -> Dimension:
    where = f"[parameters] {name}"
    forms = "{ values = [...] }, { linspace = [lo, hi, n] }, { uniform = [lo, hi] } or { normal = [mean, std] }"
    if not isinstance(table, dict):
        raise SpecError(f"{where} = {table!r}: expected one of {forms} (a constant goes to [fixed])")
    unknown = [k for k in table if k not in DIST_KEYS]
    if unknown:
        raise SpecError(f"{where}: unknown key {unknown[0]!r}; valid keys: {_choices(DIST_KEYS)}")
    if len(table) != 1:
        raise SpecError(f"{where}: give exactly one of {_choices(DIST_KEYS)} (got {_choices(table) or 'none'})")
    kind, arg = next(iter(table.items()))
    if not isinstance(arg, list):
        raise SpecError(f"{where}: {kind} = {arg!r}: expected a list")
    if kind == "values":
        if not arg:
            raise SpecError(f"{where}: empty range (values = [])")
        return Dimension(name, "grid", tuple(_coerce(where, name, x, var) for x in arg))
    if kind == "linspace":
        if len(arg) != 3 or not all(_is_number(x) for x in arg[:2]) or isinstance(arg[2], bool) or not isinstance(arg[2], int):
            raise SpecError(f"{where}: linspace = {arg!r}: expected [lo, hi, n] with an integer n")
        lo, hi, n = float(arg[0]), float(arg[1]), arg[2]
        if n < 1 or hi < lo or (hi == lo and n > 1):
            raise SpecError(f"{where}: empty range (linspace = {arg!r}; needs n >= 1 and lo < hi, or lo == hi with n = 1)")
        if var is not None and var.type != "Real":
            raise SpecError(f"{where}: linspace needs a Real parameter; {name} is {var.type} (use values = [...])")
        xs = [lo] if n == 1 else [float(f"{lo + (hi - lo) * i / (n - 1):.12g}") for i in range(n)]
        return Dimension(name, "grid", tuple(xs))
    # uniform / normal
    if len(arg) != 2 or not all(_is_number(x) and math.isfinite(x) for x in arg):
        what = "[lo, hi]" if kind == "uniform" else "[mean, std]"
        raise SpecError(f"{where}: {kind} = {arg!r}: expected {what} (two finite numbers)")
    if var is not None and var.type != "Real":
        raise SpecError(f"{where}: {kind} needs a Real parameter; {name} is {var.type} (use values = [...])")
    a, b = float(arg[0]), float(arg[1])
    if kind == "uniform" and not a < b:
        raise SpecError(f"{where}: empty range (uniform = {arg!r} needs lo < hi)")
    if kind == "normal" and not b > 0:
        raise SpecError(f"{where}: empty range (normal = {arg!r} needs std > 0; a constant goes to [fixed])")
    return Dimension(name, kind, (), (a, b))


def dimensions_of(spec: dict, known: set, check_name, not_varied=lambda name: None) -> tuple[list, list, dict]:
    """``[parameters]`` and ``[fixed]`` of a spec: (grid dimensions, random dimensions, fixed
    values of their variables' types). `check_name(section, name)` returns the name's Var
    (None for a derived name) or raises; `not_varied(name)` raises for a name that may be
    fixed but not varied; `known` are the names that are leaves even where a dotted name
    became a sub-table."""
    params = spec.get("parameters", {})
    if not isinstance(params, dict):
        raise SpecError("[parameters] must be a table")
    grid, random = [], []
    for name, table in _flatten(params, "", known, lambda t: any(k in DIST_KEYS for k in t)):
        var = check_name("[parameters]", name)
        not_varied(name)
        d = _dimension(name, table, var)
        (grid if d.kind == "grid" else random).append(d)
    fixed_t = spec.get("fixed", {})
    if not isinstance(fixed_t, dict):
        raise SpecError("[fixed] must be a table")
    fixed = {}
    varied_names = {d.name for d in grid + random}
    for name, value in _flatten(fixed_t, "", known, lambda t: False):
        var = check_name("[fixed]", name)
        if name in varied_names:
            raise SpecError(f"[fixed]: {name} is also varied in [parameters]")
        fixed[name] = _coerce("[fixed]", name, value, var)
    return grid, random, fixed


def heatmap_of(spec: dict, varied: list[str], preferred: tuple | None = None) -> tuple | None:
    """The two parameters of the heatmap: ``[plot] heatmap``, checked against the varied
    ones; else `preferred`, else the first two varied; None when fewer than two vary."""
    plot = spec.get("plot", {})
    if not isinstance(plot, dict):
        raise SpecError("[plot] must be a table")
    for k in plot:
        if k not in PLOT_KEYS:
            raise SpecError(f"[plot]: unknown key {k!r}; valid keys: {_choices(PLOT_KEYS)}")
    if "heatmap" in plot:
        hm = plot["heatmap"]
        if not (isinstance(hm, list) and len(hm) == 2 and all(isinstance(x, str) for x in hm) and hm[0] != hm[1]):
            raise SpecError(f"[plot] heatmap = {hm!r}: expected two different parameter names")
        for x in hm:
            if x not in varied:
                raise SpecError(f"[plot] heatmap: {x!r} is not varied; varied parameters: {_choices(varied) or 'none'}")
        return tuple(hm)
    if preferred is not None:
        return preferred
    return tuple(varied[:2]) if len(varied) >= 2 else None


def parse_spec(spec: dict, md=None, fmu: str | Path | None = None, path: Path | None = None) -> Study:
    """Validates a parsed TOML spec against the FMU's model description (read from the
    spec's `fmu`, or from `fmu` when given); raises SpecError naming the problem."""
    if not isinstance(spec, dict):
        raise SpecError("the spec must be a TOML table")
    unknown = [k for k in spec if k not in TOP_KEYS]
    if unknown:
        raise SpecError(f"unknown key {unknown[0]!r}; valid keys: {_choices(TOP_KEYS)}")

    fmu_path = Path(fmu) if fmu is not None else Path(spec["fmu"]) if "fmu" in spec else default_fmu()
    if md is None:
        if not fmu_path.is_file():
            raise SpecError(f"fmu = {str(fmu_path)!r}: no such file (export it with `wafer-fmu export --out DIR`)")
        from fmpy import read_model_description

        try:
            md = read_model_description(str(fmu_path))
        except Exception as e:  # noqa: BLE001 - any unreadable archive
            raise SpecError(f"fmu = {str(fmu_path)!r}: cannot read its modelDescription.xml: {e}") from e
    variables = model_vars(md)
    model = md.modelName
    names = {v.name for v in md.modelVariables}
    missing = [o for o in OUTPUTS if o not in names]
    if missing or ALGORITHM_VAR not in variables or NOISE_SEED_VAR not in variables or MASS_VAR not in variables:
        raise SpecError(f"fmu = {str(fmu_path)!r}: {model} is not a wafer-stage testbed (lacks {_choices(missing) or ALGORITHM_VAR})")
    valid = list(DERIVED) + [n for n in variables if n != ALGORITHM_VAR]

    # controllers
    ctrls = spec.get("controllers", ["PID", "SMC", "FOSTA", "ANN-FSA"])
    if not isinstance(ctrls, list) or not ctrls:
        raise SpecError(f"controllers = {ctrls!r}: expected a non-empty list of {_choices(['PID', 'SMC', 'FOSTA', 'ANN-FSA'])}")
    items = variables[ALGORITHM_VAR].items
    controllers = []
    for c in ctrls:
        key = c.upper() if isinstance(c, str) else c
        if key not in CONTROLLERS or CONTROLLERS[key][0] not in items:
            raise SpecError(f"controllers: unknown controller {c!r}; valid: PID, SMC, FOSTA, ANN-FSA (or ANN_FSA)")
        item, display = CONTROLLERS[key]
        if display in [d for d, _ in controllers]:
            raise SpecError(f"controllers: {c!r} is listed twice")
        controllers.append((display, items.index(item) + 1))

    def check_name(section: str, name: str) -> Var | None:
        if name == ALGORITHM_VAR:
            raise SpecError(f"{section}: {name} is chosen by `controllers`, not set as a parameter")
        if name in DERIVED:
            return None
        if name not in variables:
            if name in names:
                raise SpecError(f"{section}: {name!r} is not a settable parameter of {model} (it is an output or a calculated parameter); valid parameters: {_choices(valid)}")
            raise _unknown(section, name, valid)
        return variables[name]

    # parameters and fixed values
    def not_varied(name: str) -> None:
        if name == NOISE_SEED_VAR:
            raise SpecError(f"[parameters]: vary {NOISE_SEED_VAR} with the top-level noise_seeds = [...] (or \"random\")")

    grid, random, fixed = dimensions_of(spec, set(valid) | {ALGORITHM_VAR}, check_name, not_varied)
    varied_names = {d.name for d in grid + random}

    every = varied_names | set(fixed)
    for d, (target, _, _) in DERIVED.items():
        if d in every and target in every:
            raise SpecError(f"{d} and {target} are both given; {d} sets {target}: give one of them")

    # ranges (known statically: grids, uniform bounds, fixed values)
    def static_values(name):
        for d in grid:
            if d.name == name:
                return list(d.values)
        for d in random:
            if d.name == name:
                return list(d.args) if d.kind == "uniform" else []
        return [fixed[name]] if name in fixed else []

    for name in every:
        if name in DERIVED:
            continue
        for x in static_values(name):
            where = "[fixed]" if name in fixed else "[parameters]"
            _check_range(where, name, x, variables[name])
    masses = static_values(MASS_VAR) if MASS_VAR in every else [variables[MASS_VAR].start]
    if MASS_VAR in every and any(d.name == MASS_VAR and d.kind == "normal" for d in random):
        masses = []  # unbounded: out-of-range runs fail with the FMU's message
    for name in DERIVED:
        if name not in every:
            continue
        target = variables[DERIVED[name][0]]
        where = "[fixed]" if name in fixed else "[parameters]"
        for m in masses:
            lo, hi = _delta_range(name, target, m)
            for x in static_values(name):
                if not lo <= x <= hi:
                    raise SpecError(
                        f"{where}: {name} = {x!r} is outside its valid range [{lo:.6g}, {hi:.6g}] with "
                        f"{MASS_VAR} = {m:g} ({DERIVED[name][2]} = {target.name} must be in {_fmt_range(target)})"
                    )

    # noise seeds
    noise = spec.get("noise_seeds")
    if noise is not None:
        if noise == "random":
            pass
        elif isinstance(noise, list):
            if not noise:
                raise SpecError("noise_seeds: empty range (noise_seeds = [])")
            noise = [_coerce("noise_seeds", NOISE_SEED_VAR, s, variables[NOISE_SEED_VAR]) for s in noise]
            for s in noise:
                _check_range("noise_seeds", NOISE_SEED_VAR, s, variables[NOISE_SEED_VAR])
        else:
            raise SpecError(f"noise_seeds = {noise!r}: expected a list of integers or \"random\"")
        if NOISE_SEED_VAR in fixed:
            raise SpecError(f"[fixed] {NOISE_SEED_VAR} and noise_seeds are both given: give one of them")

    samples = _int_key(spec, "samples", 1, 1)
    seed = _int_key(spec, "seed", 0, 0)
    if samples > 1 and not random and noise != "random":
        raise SpecError(f"samples = {samples}, but nothing is random: add a uniform/normal parameter or noise_seeds = \"random\"")

    # stop time
    if "stop_time" in spec:
        stop = spec["stop_time"]
        if stop != "duration" and not (_is_number(stop) and math.isfinite(stop) and stop > 0):
            raise SpecError(f"stop_time = {stop!r}: expected a number > 0 [s] or \"duration\"")
        stop = stop if stop == "duration" else float(stop)
    elif any(n.startswith("trajectory.") for n in every):
        stop = "duration"
    elif md.defaultExperiment is not None and md.defaultExperiment.stopTime is not None:
        stop = float(md.defaultExperiment.stopTime)
    else:
        stop = "duration"

    varied = [d.name for d in grid + random]
    preferred = ("delta_A", "delta_B") if "delta_A" in varied and "delta_B" in varied else None
    heatmap = heatmap_of(spec, varied, preferred)

    description = spec.get("description", "")
    if not isinstance(description, str):
        raise SpecError(f"description = {description!r}: expected a string")
    run_timeout = spec.get("run_timeout", DEFAULT_RUN_TIMEOUT)
    if not (_is_number(run_timeout) and math.isfinite(run_timeout) and run_timeout > 0):
        raise SpecError(f"run_timeout = {run_timeout!r}: expected a number of seconds > 0 (the time limit of one run)")
    study = Study(
        path=path, fmu=fmu_path, model_name=model, controllers=controllers, grid=grid, random=random,
        fixed=fixed, noise_seeds=noise, samples=samples, seed=seed, stop_time=stop, heatmap=heatmap,
        vars=variables, description=description, run_timeout=float(run_timeout),
    )
    return study


def load_spec(path: str | Path, fmu: str | Path | None = None) -> Study:
    """Reads and validates a spec file (`fmu` overrides the spec's archive: the testbed, or
    the plant of a spec with ``plant = ...``, :mod:`wafer_sweep.loop_study`)."""
    path = Path(path)
    try:
        with open(path, "rb") as f:
            spec = tomllib.load(f)
    except FileNotFoundError as e:
        raise SpecError(f"spec {str(path)!r}: no such file") from e
    except tomllib.TOMLDecodeError as e:
        raise SpecError(f"spec {str(path)!r}: invalid TOML: {e}") from e
    if isinstance(spec, dict) and "plant" in spec:
        from .loop_study import parse_loop_spec

        return parse_loop_spec(spec, plant=fmu, path=path)
    return parse_spec(spec, fmu=fmu, path=path)
