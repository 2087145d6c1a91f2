"""The sweep tool under faults: on a real cluster (a ``dask scheduler`` and two ``dask worker``
processes on loopback, started here and always torn down), and interrupted.

* a worker killed in the middle of a sweep costs no row: the CSV equals the serial one,
  byte for byte;
* a run that exceeds the per-run time limit (a tiny plant.integrator_step: hours of RK4
  substeps) is recorded as failed with its parameters, serially and on the cluster, and the
  sweep goes on;
* a sweep interrupted by Ctrl-C, then killed (SIGKILL), then resumed with ``--resume``
  ends with the serial file, byte for byte, and redoes no finished run.
"""

from __future__ import annotations

import csv
import io
import os
import signal
import subprocess
import sys
import time

import pytest

from conftest import REPO, dist_dir

from sweep_support import (PYTHON_DIR, cluster, data_rows, spec_of, sweep_cmd, sweep_env, sweep_killing_a_worker,  # noqa: F401
                           testbed, wait_for)

from wafer_sweep.engine import Stats, run_dask, run_serial  # noqa: E402
from wafer_sweep.report import csv_text  # noqa: E402
from wafer_sweep.spec import parse_spec  # noqa: E402

# 2 controllers x 2 grid values x 24 noise seeds = 96 scans of ~20 ms.
SPEC96 = """
controllers = ["PID", "SMC"]
noise_seeds = [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22, 23, 24]
[parameters]
delta_B = { values = [-0.3, 0.3] }
"""

# The second run needs ~7e8 RK4 substeps: far beyond its 1.5 s.
SPEC_SLOW = """
controllers = ["PID"]
run_timeout = 1.5
[parameters]
"plant.integrator_step" = { values = [1e-4, 1e-8, 2e-4] }
[fixed]
"plant.integrator" = 1   # RK4: its fixed substep makes the run with 1e-8 s slow
"""




def test_timeout_run_is_failed_and_sweep_goes_on(testbed, cluster):
    study = spec_of(SPEC_SLOW, testbed)
    runs = study.runs()
    t0 = time.perf_counter()
    serial = run_serial(study, runs, progress=False)
    assert time.perf_counter() - t0 < 30
    assert [r["status"] for r in serial] == ["ok", "failed", "ok"], serial
    assert "time limit of 1.5 s" in serial[1]["message"] and serial[1]["rms_error"] is None
    text = csv_text(study, runs, serial)
    row = list(csv.DictReader(io.StringIO(text)))[1]
    assert row["plant.integrator_step"] == "1e-08" and row["status"] == "failed" and "run_timeout" in row["message"]

    from dask.distributed import Client

    with Client(cluster["address"], timeout=30) as client:
        stats = Stats()
        dist = run_dask(study, client=client, runs=runs, progress=False, upload=True, stats=stats)
    assert csv_text(study, runs, dist) == text
    assert stats.runs == 3 and stats.workers == 2


def test_worker_killed_mid_sweep_costs_no_row(testbed, cluster, tmp_path):
    spec = tmp_path / "spec96.toml"
    spec.write_text(SPEC96)
    study = spec_of(SPEC96, testbed)
    runs = study.runs()
    expected = csv_text(study, runs, run_serial(study, runs, progress=False))
    out = tmp_path / "cluster"
    csv_path = out / "sweep.csv"
    p, at_kill = sweep_killing_a_worker(["--spec", spec, "--fmu", testbed, "--scheduler", cluster["address"], "--out",
                                         out, "--quiet"], tmp_path, csv_path, cluster, timeout=120)
    assert p.returncode == 0, p.stdout + p.stderr
    assert at_kill < len(runs), "the sweep ended before the worker was killed"
    assert csv_path.read_text() == expected
    assert not (out / "sweep.csv.partial.json").exists()


def test_interrupted_sweep_resumes_to_the_serial_file(testbed, tmp_path):
    spec = tmp_path / "spec96.toml"
    spec.write_text(SPEC96)
    study = spec_of(SPEC96, testbed)
    runs = study.runs()
    expected = csv_text(study, runs, run_serial(study, runs, progress=False))
    out = tmp_path / "out"
    csv_path = out / "sweep.csv"
    base = ["--spec", spec, "--fmu", testbed, "--serial", "--out", out, "--quiet"]

    def start(extra=()):
        return subprocess.Popen(sweep_cmd([*base, *extra]), env=sweep_env(), cwd=tmp_path, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)

    # Ctrl-C after a few rows: exit 130, the rows kept.
    p = start()
    try:
        wait_for(lambda: data_rows(csv_path) >= 10, 60, "10 rows", p)
        p.send_signal(signal.SIGINT)
        stdout, stderr = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
            p.communicate()
    assert p.returncode == 130, stdout + stderr
    assert "--resume" in stderr
    first = data_rows(csv_path)
    assert 10 <= first < len(runs)
    assert expected.startswith(csv_path.read_text())

    # Resumed, then killed outright (SIGKILL: no clean-up at all).
    p = start(["--resume"])
    try:
        wait_for(lambda: data_rows(csv_path) >= first + 10, 60, "10 more rows", p)
        p.kill()
        p.communicate(timeout=30)
    finally:
        if p.poll() is None:
            p.kill()
            p.communicate()
    second = data_rows(csv_path)
    assert first + 10 <= second < len(runs)
    assert (out / "sweep.csv.partial.json").is_file()

    # Resumed to the end: the serial file, and only the missing runs were run.
    p = subprocess.run(sweep_cmd([*base, "--resume"]), env=sweep_env(), cwd=tmp_path, capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 0, p.stdout + p.stderr
    assert csv_path.read_text() == expected
    done = int(p.stdout.split(" runs executed")[0].rsplit("\n", 1)[-1])
    assert done == len(runs) - second, p.stdout
    assert not (out / "sweep.csv.partial.json").exists()
    for name in ("sweep_hist.png", "sweep_summary.md"):
        assert (out / name).stat().st_size > 0

