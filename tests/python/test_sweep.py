"""The Dask sweep tool (python/wafer_sweep) over the WaferStageTestbed archive.

* a 16-run sweep (grid x Monte-Carlo) on a 2-worker LocalCluster (loopback) equals the same
  sweep run serially, row for row and byte for byte, also through the command line with
  ``--scheduler`` and ``--serial``, whose figures, drawn on the cluster's workers, are
  those drawn serially, byte for byte;
* invalid specs (unknown parameter, empty range, ...) are rejected with a message naming
  the offending key, exit status 2;
* a deliberately unstable loop (SMC with a negative B_nominal: positive feedback) is
  reported as diverged, a run the FMU refuses as failed, both with their parameters.
"""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from conftest import REPO, dist_dir

from sweep_support import PYTHON_DIR, SPEC16, cli, spec_of, testbed  # noqa: F401

from wafer_sweep.engine import Stats, run_dask, run_serial  # noqa: E402
from wafer_sweep.report import csv_text  # noqa: E402
from wafer_sweep.spec import SpecError, parse_spec  # noqa: E402
from wafer_sweep.sweep import run_study  # noqa: E402  (here: a cluster's scheduler in this process, given a
# package by `Client.upload_file`, imports it from there; a module first imported later would be looked up there)





def test_cluster_equals_serial(testbed, tmp_path):
    from dask.distributed import Client, LocalCluster

    study = spec_of(SPEC16, testbed)
    runs = study.runs()
    assert len(runs) == study.n_runs == 16
    serial = run_serial(study, runs, progress=False)
    assert [r["status"] for r in serial] == ["ok"] * 16, [r["message"] for r in serial]
    assert all(0 < r["rms_error"] < r["peak_error"] < 1e-3 for r in serial)
    # The same sample values for every controller and grid point (common random numbers).
    assert len({r.params["delta_B"] for r in runs}) == 2
    # The same spec and seed give the same runs.
    assert [r.params for r in spec_of(SPEC16, testbed).runs()] == [r.params for r in runs]

    spec_file = tmp_path / "spec16.toml"
    spec_file.write_text(SPEC16)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            Client(cluster) as client:
        client.wait_for_workers(2)
        distributed = run_dask(study, client=client, runs=runs, chunk=3, progress=False)
        # The command line on the same (existing) cluster: the package is uploaded, the FMU scattered.
        p = cli(["--spec", spec_file, "--fmu", testbed, "--scheduler", cluster.scheduler_address, "--out", tmp_path / "cli",
                 "--quiet"], cwd=tmp_path)
        assert p.returncode == 0, p.stdout + p.stderr
        # The figures were drawn on the cluster's workers, each on its own.
        assert "figures drawn on the cluster's workers: hist, heatmap" in p.stdout, p.stdout
    assert distributed == serial  # row for row, every field
    text = csv_text(study, runs, serial)
    assert csv_text(study, runs, distributed) == text
    assert (tmp_path / "cli" / "sweep.csv").read_text() == text
    for name in ("sweep_hist.png", "sweep_heatmap.png", "sweep_summary.md"):
        assert (tmp_path / "cli" / name).stat().st_size > 0

    # Serial through the command line, twice: the same bytes.
    for out in ("serial1", "serial2"):
        p = cli(["--spec", spec_file, "--fmu", testbed, "--serial", "--out", tmp_path / out, "--quiet"], cwd=tmp_path)
        assert p.returncode == 0, p.stdout + p.stderr
        assert (tmp_path / out / "sweep.csv").read_bytes() == text.encode()
    # The figures drawn on the workers are those drawn in the serial process, byte for byte
    # (the same matplotlib and fonts on this machine).
    for name in ("sweep_hist.png", "sweep_heatmap.png", "sweep_summary.md"):
        assert (tmp_path / "cli" / name).read_bytes() == (tmp_path / "serial1" / name).read_bytes(), name

    header = text.splitlines()[0].split(",")
    assert header == ["run", "controller", "delta_A", "delta_B", "plant.viscous_friction", "plant.force_constant", "seed",
                      "status", "rms_error", "peak_error", "current_rms", "diverged_at", "message"]


def _without_matplotlib():
    sys.modules["matplotlib"] = None  # `import matplotlib` raises ImportError in this process from now on


def test_figures_are_drawn_by_the_client_when_the_workers_cannot(testbed, tmp_path):
    from dask.distributed import Client, LocalCluster

    study = spec_of(SPEC16, testbed)
    run_study(study, out=tmp_path / "serial", serial=True, progress=False)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            Client(cluster) as client:
        client.wait_for_workers(2)
        client.run(_without_matplotlib)
        stats = Stats()
        run_study(study, out=tmp_path / "cluster", client=client, progress=False, stats=stats)
    assert stats.figures_on_workers == []  # both figure tasks failed: ImportError on the workers
    for name in ("sweep.csv", "sweep_hist.png", "sweep_heatmap.png", "sweep_summary.md"):
        assert (tmp_path / "cluster" / name).read_bytes() == (tmp_path / "serial" / name).read_bytes(), name


def test_a_table_too_large_to_send_is_drawn_by_the_client(testbed):
    from wafer_sweep import engine

    class Unreachable:
        def __getattr__(self, name):
            raise AssertionError(f"the cluster was asked ({name}) for a table of more than "
                                 f"{engine.FIGURES_ON_WORKERS_MAX_RUNS} runs")

    study = spec_of(SPEC16, testbed)
    assert engine.draw_figures(Unreachable(), study, [{}] * (engine.FIGURES_ON_WORKERS_MAX_RUNS + 1)) == {}


@pytest.mark.parametrize(
    "body, named",
    [
        ('[parameters]\n"plant.masss" = { values = [9.0, 11.0] }', ["'plant.masss'", "plant.mass"]),
        ('[parameters]\n"controller.gain" = { uniform = [0.0, 1.0] }', ["'controller.gain'", "valid parameters"]),
        ('[fixed]\nplant.frobnicate = 1.0', ["'plant.frobnicate'"]),
        ('[parameters]\ndelta_A = { linspace = [0.5, -0.5, 5] }', ["delta_A", "empty range"]),
        ('[parameters]\ndelta_A = { values = [] }', ["delta_A", "empty range"]),
        ('[parameters]\ndelta_B = { uniform = [0.2, 0.2] }', ["delta_B", "empty range"]),
        ('[parameters]\ndelta_B = { linspace = [-0.5, 0.5, 0] }', ["delta_B", "empty range"]),
        ('noise_seeds = []', ["noise_seeds", "empty range"]),
        ('[parameters]\ndelta_B = { linspace = [-1.5, 0.5, 5] }', ["delta_B = -1.5", "valid range", "plant.force_constant"]),
        ('[parameters]\n"plant.mass" = { values = [0.0, 10.0] }', ["plant.mass = 0.0", "[0.001, 10000] kg"]),
        ('[parameters]\nrms_error = { values = [1.0] }', ["'rms_error'", "not a settable parameter"]),
        ('[parameters]\ndelta_A = { linspace = [-0.5, 0.5, 3], step = 2 }', ["delta_A", "'step'", "valid keys"]),
        ('controllers = ["PID", "LQR"]', ["'LQR'", "PID, SMC, FOSTA, ANN-FSA"]),
        ('stop_tme = 1.0', ["'stop_tme'", "stop_time"]),
        ('samples = 5\n[parameters]\ndelta_A = { values = [0.0] }', ["samples = 5", "nothing is random"]),
        ('[parameters]\n"plant.noise_seed" = { values = [1, 2] }', ["plant.noise_seed", "noise_seeds"]),
        ('[parameters]\ndelta_B = { values = [0.0] }\n[fixed]\n"plant.force_constant" = 30.0', ["delta_B", "plant.force_constant"]),
    ],
)
def test_invalid_spec_is_rejected(testbed, body, named):
    with pytest.raises(SpecError) as e:
        spec_of(body, testbed)
    for word in named:
        assert word in str(e.value), f"{word!r} not in: {e.value}"


def test_invalid_spec_exits_nonzero(testbed, tmp_path):
    for i, (body, word) in enumerate((
        ('[parameters]\n"plant.masss" = { values = [9.0, 11.0] }', "plant.masss"),
        ('[parameters]\ndelta_A = { linspace = [0.0, 0.0, 4] }', "delta_A"),
    )):
        spec = tmp_path / f"bad{i}.toml"
        spec.write_text(body)
        p = cli(["--spec", spec, "--fmu", testbed, "--serial", "--out", tmp_path / "out"], cwd=tmp_path)
        assert p.returncode == 2, p.stdout + p.stderr
        assert word in p.stderr and "error:" in p.stderr, p.stderr
        assert not (tmp_path / "out").exists(), "an invalid spec must not run"


def test_default_study_is_valid(testbed, tmp_path):
    p = cli(["--spec", REPO / "python" / "specs" / "default.toml", "--fmu", testbed, "--check"], cwd=tmp_path)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "484 runs" in p.stdout, p.stdout


def test_unstable_loop_is_diverged_and_refused_run_failed(testbed, tmp_path):
    # SMC with B_nominal < 0: its control acts with the wrong sign (positive feedback).
    spec = """
controllers = ["SMC"]
[parameters]
"controller.B_nominal" = { values = [3.9124, -3.9124] }
"trajectory.scan_velocity" = { values = [0.032, 5.0] }   # 5 m/s cannot be reached within the stroke
"""
    study = spec_of(spec, testbed)
    assert study.stop_time == "duration"  # a trajectory parameter varies
    runs = study.runs()
    results = run_serial(study, runs, progress=False)
    by = {(r.params["controller.B_nominal"], r.params["trajectory.scan_velocity"]): res for r, res in zip(runs, results)}
    assert len(results) == 4

    ok = by[(3.9124, 0.032)]
    assert ok["status"] == "ok" and 0 < ok["rms_error"] < 1e-5, ok

    div = by[(-3.9124, 0.032)]
    assert div["status"] == "diverged", div
    assert 0 < div["diverged_at"] < 1.0 and "diverged" in div["message"], div
    assert div["rms_error"] > 0 and div["peak_error"] > 1e-3  # metrics up to the stop, kept

    for b in (3.9124, -3.9124):
        bad = by[(b, 5.0)]
        assert bad["status"] == "failed", bad
        assert "scan_velocity" in bad["message"] and bad["rms_error"] is None, bad

    import csv
    import io

    table = list(csv.DictReader(io.StringIO(csv_text(study, runs, results))))
    assert [int(r["run"]) for r in table] == [0, 1, 2, 3]  # every run, none dropped
    assert [r["status"] for r in table] == ["ok", "failed", "diverged", "failed"]
    assert table[2]["controller.B_nominal"] == "-3.9124" and table[2]["trajectory.scan_velocity"] == "0.032"
    assert float(table[2]["stop_time"]) == pytest.approx(6.796) and float(table[2]["diverged_at"]) < 1.0
    assert table[1]["trajectory.scan_velocity"] == "5.0" and table[1]["rms_error"] == "" and "scan_velocity" in table[1]["message"]


def test_readme_spec_example_is_valid(testbed):
    import re

    text = (PYTHON_DIR / "README.md").read_text()
    blocks = re.findall(r"```toml\n(.*?)```", text, flags=re.S)
    assert blocks, "python/README.md lost its spec example"
    study = spec_of(blocks[0], testbed)
    assert study.n_runs == 4 * 11 * 3 * 3 * 100
    assert study.heatmap == ("delta_A", "delta_B") and study.fixed["controller.h2"] == 2.0e4


def test_dotted_names_as_sub_tables(testbed):
    study = spec_of('controllers = ["ANN_FSA"]\n[parameters.plant]\nmass = { values = [9.0, 11.0] }\n'
                    '[fixed.controller]\nh2 = 100.0\n', testbed)
    assert study.varied == ["plant.mass"] and study.fixed == {"controller.h2": 100.0}
    assert study.controllers == [("ANN-FSA", 4)] and study.n_runs == 2
