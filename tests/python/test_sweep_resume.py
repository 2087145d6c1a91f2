"""The sweep's runs on a reused FMU instance, sweep.csv as results arrive, and --resume.

* a scan on the reused instance (wafer_sweep.testbed, fmi2Reset between runs) gives the
  same result, field for field (metrics, status, messages, stop time), as one
  ``fmpy.simulate_fmu`` call per scan, also for diverged and refused runs and per-run
  trajectory durations, in any order;
* the progressive sweep.csv is at every moment the header and the first runs in run
  order, whatever the order in which results arrive, and complete it is the serial file;
* --resume keeps the rows of the file, drops a row cut off by an interruption, runs the
  rest and ends with the serial file; a file of another study (other columns, other
  parameter values, other [fixed] values) or no file at all is refused with exit status 2,
  a message naming what differs, and nothing written.
"""

from __future__ import annotations

import os
import random
import re
import subprocess
import sys

import pytest

from conftest import REPO, dist_dir

from sweep_support import PYTHON_DIR, SPEC16, cli, spec_of, testbed  # noqa: F401

from wafer_sweep import testbed as tb  # noqa: E402
from wafer_sweep.engine import digest_of, run_serial  # noqa: E402
from wafer_sweep.report import CsvWriter, ResumeError, csv_text, identity_path  # noqa: E402
from wafer_sweep.spec import SpecError, parse_spec  # noqa: E402
from wafer_sweep.sweep import run_study  # noqa: E402

# ok, diverged (SMC with B_nominal < 0: positive feedback) and refused (5 m/s cannot be
# reached within the stroke) runs, with per-run durations (1 or 2 cycles).
MIXED = """
controllers = ["SMC", "PID"]
[parameters]
"controller.B_nominal" = { values = [3.9124, -3.9124] }
"trajectory.scan_velocity" = { values = [0.032, 5.0] }
"trajectory.cycles" = { values = [1, 2] }
"""





def simulate_fmu_run(run, unzipdir, md, default_step) -> dict:
    """A scan as one fmpy.simulate_fmu call on a new instance (what the sweep did before it
    kept its instances)."""
    from fmpy import simulate_fmu

    messages = []

    def logger(_env, _instance, status, _category, message):
        if status >= 1:
            messages.append(message.decode("utf-8", "replace") if isinstance(message, bytes) else str(message))

    def sim(stop, outputs):
        return simulate_fmu(unzipdir, model_description=md, validate=False, start_values=dict(run.start_values),
                            stop_time=stop, output_interval=stop, output=list(outputs), debug_logging=True, logger=logger)

    out = tb.empty_result(run.index)
    try:
        step = float(run.start_values.get("step", default_step))
        stop = run.stop_time
        if stop == "duration":
            stop = float(sim(step, ["trajectory.duration"])["trajectory.duration"][-1])
            messages.clear()
        stop = max(1, round(float(stop) / step)) * step
        out["stop_time"] = stop
        last = sim(stop, tb.OUTPUTS)[-1]
        for m in tb.METRICS:
            out[m] = float(last[m])
        if bool(last["diverged"]):
            out["status"] = "diverged"
            hit = next((h for h in map(tb._DIVERGED_AT.search, messages) if h), None)
            out["diverged_at"] = float(hit.group(1)) if hit else None
        else:
            out["status"] = "ok"
    except Exception as e:  # noqa: BLE001
        out["status"] = "failed"
        messages.append(f"{type(e).__name__}: {e}")
    out["message"] = " | ".join(dict.fromkeys(messages))
    return out


def test_reused_instance_equals_simulate_fmu(testbed):
    study = spec_of(MIXED, testbed)
    runs = study.runs()
    unzipdir, md, step = tb.prepare(str(testbed), digest_of(testbed.read_bytes()))
    expected = [simulate_fmu_run(r, unzipdir, md, step) for r in runs]
    assert {r["status"] for r in expected} == {"ok", "diverged", "failed"}
    assert any("diverged" in r["message"] for r in expected) and any("scan_velocity" in r["message"] for r in expected)
    bed = tb.Testbed(unzipdir, md, step)
    try:
        # In order, then shuffled (a failed run leaves its instance; the next gets a new one).
        assert [bed.run(r.index, r.start_values, r.stop_time) for r in runs] == expected
        order = list(range(len(runs)))
        random.Random(3).shuffle(order)
        assert [bed.run(runs[i].index, runs[i].start_values, runs[i].stop_time) for i in order] == [expected[i] for i in order]
    finally:
        bed.close()
    assert bed.fmu_s > 0


def test_csv_grows_in_run_order(testbed, tmp_path):
    study = spec_of(SPEC16, testbed)
    runs = study.runs()
    results = [dict(tb.empty_result(r.index), message=f"run {r.index}", stop_time=6.796) for r in runs]
    full = csv_text(study, runs, results)
    path = tmp_path / "sweep.csv"
    w = CsvWriter(path, study, runs)
    order = list(range(len(runs)))
    random.Random(1).shuffle(order)
    try:
        for k in order:
            w.add([results[k]])
            text = path.read_text()
            assert full.startswith(text) and text.endswith("\n")
            assert text.count("\n") - 1 == w.written
    finally:
        w.close()
    assert path.read_text() == full
    assert identity_path(path).is_file()
    w.close(complete=True)
    assert not identity_path(path).exists()


@pytest.fixture(scope="module")
def serial16(testbed, tmp_path_factory):
    study = spec_of(SPEC16, testbed)
    runs = study.runs()
    results = run_serial(study, runs, progress=False)
    d = tmp_path_factory.mktemp("spec")
    spec = d / "spec16.toml"
    spec.write_text(SPEC16)
    return study, runs, results, csv_text(study, runs, results), spec


def test_resume_keeps_rows_and_drops_a_cut_row(testbed, serial16, tmp_path):
    study, runs, results, text, spec = serial16
    out = tmp_path / "out"
    out.mkdir()
    lines = text.splitlines(keepends=True)
    # 6 whole rows and half of the seventh, as an interruption may leave them.
    (out / "sweep.csv").write_text("".join(lines[:7]) + lines[7][: len(lines[7]) // 2])
    _, _, res, paths = run_study(spec_of(SPEC16, testbed), out=out, serial=True, progress=False, resume=True)
    assert (out / "sweep.csv").read_text() == text
    assert res == results  # every field, also of the kept rows
    assert not identity_path(out / "sweep.csv").exists()
    # A complete file: nothing to run, the same file.
    _, _, res, _ = run_study(spec_of(SPEC16, testbed), out=out, serial=True, progress=False, resume=True)
    assert res == results and (out / "sweep.csv").read_text() == text


def _unchanged(out, before: dict) -> None:
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before, "a refused --resume must write nothing"


@pytest.mark.parametrize("case", ["other values", "other columns", "other fixed", "no file"])
def test_resume_of_another_study_is_refused(testbed, serial16, tmp_path, case):
    study, runs, results, text, spec = serial16
    out = tmp_path / "out"
    out.mkdir()
    lines = text.splitlines(keepends=True)
    if case == "other values":  # the same columns, delta_A = [-0.4, 0.5]
        body = SPEC16.replace("values = [-0.5, 0.5]", "values = [-0.4, 0.5]")
        (out / "sweep.csv").write_text("".join(lines[:5]))
        named = ["row 1 (run 0)", "delta_A = '-0.5'", "delta_A = '-0.4'"]
    elif case == "other columns":
        body = SPEC16.replace('delta_A = { values = [-0.5, 0.5] }\n', "")
        (out / "sweep.csv").write_text("".join(lines[:5]))
        named = ["has the columns", "run,controller,delta_A,delta_B", "this spec writes", "run,controller,delta_B,"]
    elif case == "other fixed":  # rows alike, but another disturbance: only the kept identity tells
        body = SPEC16.replace("plant.disturbance_amplitude = 0.03", "plant.disturbance_amplitude = 0.01")
        w = CsvWriter(out / "sweep.csv", study, runs)
        w.add(results[:5])
        w.close()
        named = ["another study", "[fixed]", "0.03", "0.01", "sweep.csv.partial.json"]
    else:
        body = SPEC16
        named = ["sweep.csv", "no such file"]
    other = tmp_path / "other.toml"
    other.write_text(body)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    p = cli(["--spec", other, "--fmu", testbed, "--serial", "--out", out, "--resume", "--quiet"], cwd=tmp_path)
    assert p.returncode == 2, p.stdout + p.stderr
    assert "error: --resume" in p.stderr
    for word in named:
        assert word in p.stderr, f"{word!r} not in: {p.stderr}"
    _unchanged(out, before)
    if case != "no file":
        with pytest.raises(ResumeError):
            run_study(spec_of(body, testbed), out=out, serial=True, progress=False, resume=True)
        _unchanged(out, before)


def test_run_timeout_option_is_checked(testbed, tmp_path):
    with pytest.raises(SpecError, match=re.escape("run_timeout = 0: expected a number of seconds > 0")):
        spec_of("run_timeout = 0\n" + SPEC16, testbed)
    assert spec_of("run_timeout = 2.5\n" + SPEC16, testbed).run_timeout == 2.5
    spec = tmp_path / "spec16.toml"
    spec.write_text(SPEC16)
    p = cli(["--spec", spec, "--fmu", testbed, "--serial", "--out", tmp_path / "out", "--run-timeout", "0"], cwd=tmp_path)
    assert p.returncode == 2 and "--run-timeout" in p.stderr, p.stderr
    assert not (tmp_path / "out").exists()
