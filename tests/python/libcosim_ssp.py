"""Runs WaferStageLoop.ssp in libcosim (libcosimpy 0.0.6) through ``from_ssp_file``, as a
separate process (a model error in libcosim's worker threads aborts the process; see
libcosim_loop.py), and saves the observed signals.

    python libcosim_ssp.py '{"ssp": "WaferStageLoop.ssp", "step_ns": 1000000, "stop_ns": ..., "out": "x.npz",
                             "observed": [["plant", "x_mm"], ...]}'

``ssp`` is the package, or one of its SSD files in an unpacked copy (a variant);
``step_ns`` null lets libcosim take the step from the SSD's OSP annotation; ``observed``
defaults to the signals of the project's own loop. Everything about the system (the three
FMUs, the connections, their linear transformations, the parameter sets) comes from the
SSD: nothing is added or connected here. The time series are read around libcosimpy's step-0 quirk as
in libcosim_loop.py.
"""

import json
import sys

import numpy as np
from libcosimpy.CosimEnums import CosimVariableType
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimObserver import CosimObserver

OBSERVED = [
    ("trajectory", "position"),
    ("trajectory", "acceleration"),
    ("plant", "position_measured"),
    ("plant", "position"),
    ("controller", "current"),
    ("controller", "position_measured"),  # inputs: what the SSD's connections delivered
    ("controller", "reference_acceleration"),
    ("plant", "current"),
]


def run(cfg):
    log_output_level(CosimLogLevel.WARNING)
    stop_ns = int(cfg["stop_ns"])
    if cfg.get("step_ns") is None:
        ex = CosimExecution.from_ssp_file(cfg["ssp"])
        step_ns = int(cfg["expected_step_ns"])
    else:
        step_ns = int(cfg["step_ns"])
        ex = CosimExecution.from_ssp_file(cfg["ssp"], step_size=step_ns)
    n_steps = stop_ns // step_ns
    assert n_steps * step_ns == stop_ns
    observed = [tuple(o) for o in cfg.get("observed", OBSERVED)]
    idx = {s.name.decode(): s.index for s in ex.slave_infos()}
    assert sorted(idx) == ["controller", "plant", "trajectory"], idx
    vr = {n: {v.name.decode(): v.reference for v in ex.slave_variables(i)} for n, i in idx.items()}

    series = CosimObserver.create_time_series()
    assert ex.add_observer(series)
    for name, var in observed:
        assert series.start_time_series(idx[name], vr[name][var], CosimVariableType.REAL)
    assert ex.simulate_until(target_time=stop_ns), f"simulate_until failed: {ex.status()}"
    assert ex.status().current_time == stop_ns

    result = {}
    for name, var in observed:
        t0, s0, v0 = series.time_series_real_samples(idx[name], vr[name][var], from_step=0, sample_count=2)
        t, s, v = series.time_series_real_samples(idx[name], vr[name][var], from_step=1, sample_count=n_steps)
        steps = list(s0) + list(s)
        assert steps == list(range(n_steps + 1)), f"{name}.{var}: steps {steps[:3]}..{steps[-3:]} ({len(steps)})"
        result[f"{name}.{var}"] = np.array(list(v0) + list(v))
        result["time_ns"] = np.array(list(t0) + list(t), dtype=np.int64)
    result["ignored_enumeration"] = np.array("algorithm" not in vr["controller"])
    result["num_slaves"] = np.array(ex.num_slaves())
    np.savez(cfg["out"], **result)


if __name__ == "__main__":
    run(json.loads(sys.argv[1]))
