"""The closed loop in libcosim (libcosimpy 0.0.6), run as a separate process.

    python libcosim_loop.py '{"trajectory": ..., "controller": ..., "plant": ..., "stop_ns": ...,
                              "step_ns": ..., "real": {"plant": {...}}, "integer": {...}, "out": "x.npz"}'

Why a separate process: libcosim steps the slaves in worker threads, and a model error
there (an fmi2Error from doStep or from fmi2GetReal in initialization mode) escapes as a C++
exception that calls std::terminate: the whole Python process aborts. Run in a child, a
failing FMU is a failed test with the child's log, not a crashed test session.

What libcosim does (libcosim's fixed_step_algorithm and fmi/v2/fmu.cpp): time is an integer
count of nanoseconds; each slave gets fmi2DoStep(t_n, t_{n+1} - t_n) with
t_n = double(n * step_ns) / 1e9 (so h_n is not always the same double); after every step
the outputs at t_{n+1} are copied to the connected inputs (Jacobi). libcosim 0.0.6 ignores
Enumeration variables, so `algorithm` cannot be set through it: the caller passes a
controller archive exported with the algorithm as its start value.

The time-series observer is read around a libcosimpy quirk: `time_series_real_samples`
trims its result by counting step numbers equal to 0, which also counts the real step 0;
step 0 is therefore read on its own (from_step=0, sample_count=2 returns it alone) and
steps 1..N with from_step=1.
"""

import json
import sys

import numpy as np
from libcosimpy.CosimEnums import CosimVariableType
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimObserver import CosimObserver
from libcosimpy.CosimSlave import CosimLocalSlave

CONNECTIONS = [
    ("plant", "position_measured", "controller", "position_measured"),
    ("trajectory", "position", "controller", "reference_position"),
    ("trajectory", "velocity", "controller", "reference_velocity"),
    ("trajectory", "acceleration", "controller", "reference_acceleration"),
    ("controller", "current", "plant", "current"),
]
OBSERVED = [
    ("trajectory", "position"),
    ("plant", "position_measured"),
    ("plant", "position"),
    ("controller", "current"),
    ("controller", "position_measured"),  # an input: shows what the controller was given
    ("plant", "current"),  # an input
]


def run(cfg):
    log_output_level(CosimLogLevel.WARNING)
    step_ns, stop_ns = int(cfg["step_ns"]), int(cfg["stop_ns"])
    n_steps = stop_ns // step_ns
    assert n_steps * step_ns == stop_ns
    ex = CosimExecution.from_step_size(step_size=step_ns)
    idx = {}
    slaves = []  # keep the CosimLocalSlave objects alive
    for name in ("trajectory", "controller", "plant"):
        slave = CosimLocalSlave(fmu_path=cfg[name], instance_name=name)
        slaves.append(slave)
        idx[name] = ex.add_local_slave(slave)
        assert idx[name] >= 0, f"add_local_slave({cfg[name]}) failed"
    vr = {n: {v.name.decode(): v.reference for v in ex.slave_variables(i)} for n, i in idx.items()}

    for name, values in cfg.get("real", {}).items():
        for var, value in values.items():
            assert ex.real_initial_value(idx[name], vr[name][var], float(value)), f"{name}.{var}"
    for name, values in cfg.get("integer", {}).items():
        for var, value in values.items():
            assert ex.integer_initial_value(idx[name], vr[name][var], int(value)), f"{name}.{var}"
    for a, out, b, inp in CONNECTIONS:
        rc = ex.connect_real_variables(idx[a], vr[a][out], idx[b], vr[b][inp])
        assert rc == 0, f"connect {a}.{out} -> {b}.{inp}: {rc}"

    series = CosimObserver.create_time_series()
    last = CosimObserver.create_last_value()
    assert ex.add_observer(series) and ex.add_observer(last)
    for name, var in OBSERVED:
        assert series.start_time_series(idx[name], vr[name][var], CosimVariableType.REAL)

    assert ex.simulate_until(target_time=stop_ns), f"simulate_until failed: {ex.status()}"
    status = ex.status()
    assert status.current_time == stop_ns, status

    result = {}
    for name, var in OBSERVED:
        t0, s0, v0 = series.time_series_real_samples(idx[name], vr[name][var], from_step=0, sample_count=2)
        t, s, v = series.time_series_real_samples(idx[name], vr[name][var], from_step=1, sample_count=n_steps)
        steps = list(s0) + list(s)
        assert steps == list(range(n_steps + 1)), f"{name}.{var}: steps {steps[:3]}..{steps[-3:]} ({len(steps)})"
        result[f"{name}.{var}"] = np.array(list(v0) + list(v))
        result["time_ns"] = np.array(list(t0) + list(t), dtype=np.int64)
        result[f"last.{name}.{var}"] = np.array(last.last_real_values(idx[name], [vr[name][var]]))
    result["ignored_enumeration"] = np.array("algorithm" not in vr["controller"])
    np.savez(cfg["out"], **result)


if __name__ == "__main__":
    run(json.loads(sys.argv[1]))
