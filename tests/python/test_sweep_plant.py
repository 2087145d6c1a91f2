"""Studies of a plant the project's code has never seen (``tests/plants``: StiffStage and
StickSlipStage built here as FMI 2.0 Model Exchange, FMI 3.0 Model Exchange and FMI 3.0
Co-Simulation), with spreads of the plant's own parameters (:mod:`wafer_sweep.loop_study`).

* every row of a study equals ``wafer-fmu simulate --plant ... --plant-set ... --set ...`` of
  the same run, bit for bit (its summary line's five numbers), for each kind;
* the same spec gives the same ``sweep.csv`` byte for byte serially, on a LocalCluster and on
  a cluster of two workers; a plant that segfaults on a parameter value (StiffStage built
  with ``-DSEGFAULT_ABOVE_ZETA``) fails those runs only, with the signal, and the other rows
  are those of the plant that does not crash; a worker killed mid-study costs no row;
* a bad spec is refused before anything runs or is written (exit 2), with the command's
  messages for the plant and its mapping; ``--resume`` and ``--run-timeout`` as for the
  testbed; the installed ``wafer-sweep`` runs it.
"""

from __future__ import annotations

import csv
import io
import os
import subprocess

import pytest

import foreign_plants as fp
from conftest import bin_path, dist_dir, tool
from sweep_support import cli, cluster, sweep_killing_a_worker  # noqa: F401

#: (plant, kind, the parameters varied and fixed): each a study of 2 controllers x a grid of
#: 2 x 2 Monte-Carlo samples = 8 runs of 0.4 s.
STUDIES = {
    ("StiffStage", "me2"): ('"plant.m_carriage_kg" = { normal = [9.5, 0.5] }\n'
                            '"plant.f_flex_Hz" = { values = [1200.0, 1500.0] }\n', '"plant.zeta_flex" = 0.02\n'),
    ("StiffStage", "me3"): ('"plant.m_carriage_kg" = { normal = [9.5, 0.5] }\n'
                            '"plant.tau_amp_s" = { values = [2e-5, 4e-5] }\n',
                            '"controller.pid_crossover_frequency" = 25.0\n'),
    ("StiffStage", "cs3"): ('"plant.m_flex_kg" = { uniform = [0.3, 0.7] }\n'
                            '"plant.f_flex_Hz" = { values = [1200.0, 1500.0] }\n', ""),
    ("StickSlipStage", "me3"): ('"plant.m_kg" = { normal = [10.0, 0.5] }\n'
                                '"plant.F_coulomb_N" = { values = [0.6, 1.0] }\n', '"plant.tau_amp_s" = 1e-4\n'),
}
STOP = 0.4


def spec_text(plant, plant_id, extra="", parameters=None, fixed=None, samples=2, stop=STOP, controllers=None):
    kind_params = STUDIES.get((plant_id, plant.parent.name), next(iter(STUDIES.values())))
    parameters = kind_params[0] if parameters is None else parameters
    fixed = kind_params[1] if fixed is None else fixed
    maps = ", ".join(f'"{m}"' for m in fp.map_args(plant_id)[1::2])
    return (f'plant = "{plant}"\nmap = [{maps}]\nfmus = "{dist_dir().resolve()}"\n'
            f'controllers = {controllers or ["PID", "ANN-FSA"]!r}\nstop_time = {stop!r}\nsamples = {samples}\nseed = 3\n'
            f'{extra}[parameters]\n{parameters}[fixed]\n{fixed}')


@pytest.fixture(scope="module")
def plants(tmp_path_factory):
    d = tmp_path_factory.mktemp("study-plants")
    out = {key: fp.build(key[0], key[1], d) for key in STUDIES}
    out["StiffStage", "me3-segfault"] = fp.build("StiffStage", "me3", d, segfault_above_zeta=0.05)
    return out


def run_cli(tmp_path, text, *args, name="spec.toml"):
    spec = tmp_path / name
    spec.write_text(text)
    return cli(["--spec", spec, *args], cwd=tmp_path, timeout=600)


def read_rows(path):
    return list(csv.DictReader(io.StringIO(path.read_text())))


def simulate_row(plant, plant_id, row, fixed):
    """``wafer-fmu simulate`` of the row's run: its summary line as {name: float}."""
    cmd = [str(bin_path()), "simulate", "--fmus", str(dist_dir().resolve()), "--plant", str(plant), *fp.map_args(plant_id),
           "--stop", repr(STOP), "--set", f"controller.algorithm={row['controller'].replace('-', '_')}"]
    for name, value in {**fixed, **{k: v for k, v in row.items() if "." in k}}.items():
        model, _, var = name.partition(".")
        cmd += ["--plant-set", f"{var}={value}"] if model == "plant" else ["--set", f"{name}={value}"]
    if plant.parent.name == "me3" or plant.parent.name == "me2":
        cmd += ["--plant-interface", "me"]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, f"{' '.join(cmd)}:\n{p.stderr}"
    return {k: float(v) for k, v in (kv.split("=") for kv in p.stdout.split())}


@pytest.mark.parametrize("plant_id,kind", list(STUDIES))
def test_every_row_of_a_study_is_the_commands_run(plants, tmp_path, plant_id, kind):
    plant = plants[plant_id, kind]
    p = run_cli(tmp_path, spec_text(plant, plant_id), "--serial", "--out", tmp_path / "out", "--quiet")
    assert p.returncode == 0, p.stdout + p.stderr
    assert f"8 runs = 2 controllers x" in p.stdout and f"({plant_id}, " in p.stdout, p.stdout
    rows = read_rows(tmp_path / "out" / "sweep.csv")
    assert len(rows) == 8 and all(r["status"] == "ok" for r in rows), rows
    fixed = {}
    for line in STUDIES[plant_id, kind][1].splitlines():
        k, _, v = line.partition(" = ")
        fixed[k.strip('"')] = v
    names = {"rms_error": "rms_error_m", "peak_error": "peak_error_m", "rms_true_error": "rms_true_error_m",
             "peak_true_error": "peak_true_error_m", "current_rms": "rms_current_a"}
    for row in rows:
        printed = simulate_row(plant, plant_id, row, fixed)
        for column, key in names.items():
            assert float(row[column]) == printed[key], f"run {row['run']}: {column} {row[column]} != {printed[key]}"
    # The spreads move the numbers; the sensor of StickSlipStage lags its true position.
    assert len({r["rms_error"] for r in rows}) == 8
    lag = [abs(float(r["rms_true_error"]) - float(r["rms_error"])) for r in rows]
    if plant_id == "StickSlipStage":
        assert min(lag) > 1e-8, lag
    else:
        assert max(lag) == 0.0, lag
    for column in ("ma", "msd", "settling_time", "current_peak", "saturation_duty"):
        assert all(r[column] != "" for r in rows), column
    summary = (tmp_path / "out" / "sweep_summary.md").read_text()
    assert f"Sweep of {plant_id}: 8 runs" in summary and "true-error RMS max [um]" in summary


def test_the_installed_wafer_sweep_runs_a_plant_study(plants, tmp_path):
    plant = plants["StiffStage", "me3"]
    (tmp_path / "spec.toml").write_text(spec_text(plant, "StiffStage", samples=1,
                                                  parameters='"plant.f_flex_Hz" = { values = [1200.0, 1500.0] }\n'))
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    p = subprocess.run([tool("wafer-sweep"), "--spec", "spec.toml", "--serial", "--out", "out", "--quiet"],
                       cwd=tmp_path, capture_output=True, text=True, timeout=300, env=env)
    assert p.returncode == 0, p.stdout + p.stderr
    assert [r["status"] for r in read_rows(tmp_path / "out" / "sweep.csv")] == ["ok"] * 4


def crash_spec(plant):
    return spec_text(plant, "StiffStage", parameters='"plant.m_carriage_kg" = { normal = [9.5, 0.5] }\n'
                     '"plant.zeta_flex" = { values = [0.02, 0.1, 0.03] }\n', fixed="")


def test_a_crashing_plant_costs_its_runs_only_and_the_cluster_writes_the_serial_file(plants, cluster, tmp_path):
    crashing, sound = plants["StiffStage", "me3-segfault"], plants["StiffStage", "me3"]
    serial = run_cli(tmp_path, crash_spec(crashing), "--serial", "--out", tmp_path / "serial", "--quiet")
    assert serial.returncode == 0, serial.stdout + serial.stderr
    rows = read_rows(tmp_path / "serial" / "sweep.csv")
    assert len(rows) == 12
    for r in rows:
        if r["plant.zeta_flex"] == "0.1":
            assert r["status"] == "failed" and r["rms_error"] == "", r
            assert "the FMU process died during the run (killed by SIGSEGV (exit status -11))" in r["message"], r
        else:
            assert r["status"] == "ok", r
    # The rows that did not crash are those of the same plant built without the fault.
    p = run_cli(tmp_path, crash_spec(sound), "--serial", "--out", tmp_path / "sound", "--quiet", name="sound.toml")
    assert p.returncode == 0, p.stdout + p.stderr
    for a, b in zip(rows, read_rows(tmp_path / "sound" / "sweep.csv")):
        if a["status"] == "ok":
            assert a == b
    html = (tmp_path / "serial" / "sweep_report.html").read_text()
    assert html.split("Runs that diverged or failed (4)")[1].count("killed by SIGSEGV") == 4, html
    expected = (tmp_path / "serial" / "sweep.csv").read_bytes()
    local = run_cli(tmp_path, crash_spec(crashing), "--workers", "2", "--out", tmp_path / "local", "--quiet")
    assert local.returncode == 0, local.stdout + local.stderr
    assert (tmp_path / "local" / "sweep.csv").read_bytes() == expected
    remote = run_cli(tmp_path, crash_spec(crashing), "--scheduler", cluster["address"], "--out", tmp_path / "remote",
                     "--quiet")
    assert remote.returncode == 0, remote.stdout + remote.stderr
    assert (tmp_path / "remote" / "sweep.csv").read_bytes() == expected


def test_the_margins_of_each_pid_run_are_analyzes_on_that_plant(plants, tmp_path):
    """``margins = true``: PID's margins on each PID run's plant, those of ``wafer-fmu analyze
    --plant ... --plant-set ...`` (its analysis.csv, the plant's column) bit for bit; the
    report is one self-contained page with the worst runs."""
    plant = plants["StiffStage", "me3"]
    text = spec_text(plant, "StiffStage", extra="margins = true\n", samples=1, fixed="",
                     parameters='"plant.m_carriage_kg" = { values = [7.0, 12.0] }\n')
    p = run_cli(tmp_path, text, "--serial", "--out", tmp_path / "out", "--quiet")
    assert p.returncode == 0, p.stdout + p.stderr
    rows = read_rows(tmp_path / "out" / "sweep.csv")
    names = {"pid_phase_margin_deg": "phase_margin", "pid_crossover_hz": "crossover_frequency",
             "pid_gain_margin_db": "gain_margin", "pid_ms": "sensitivity_peak_ms"}
    pms = []
    for row in rows:
        if row["controller"] != "PID":
            assert all(row[c] == "" for c in (*names, "margins_from")), row
            continue
        assert row["margins_from"] == "linearised", row
        out = tmp_path / f"analyze-{row['run']}"
        cmd = [str(bin_path()), "analyze", "--plant", str(plant), *fp.map_args("StiffStage"), "--plant-set",
               f"m_carriage_kg={row['plant.m_carriage_kg']}", "--out", str(out)]
        a = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
        assert a.returncode == 0, a.stderr
        table = {r["name"]: r["plant"] for r in csv.DictReader(open(out / "analysis.csv")) if r["loop"] == "pid"}
        for column, name in names.items():
            assert float(row[column]) == float(table[name]), f"run {row['run']} {column}: {row[column]} != {table[name]}"
        pms.append(float(row["pid_phase_margin_deg"]))
    assert len(pms) == 2 and pms[0] != pms[1], pms
    html = (tmp_path / "out" / "sweep_report.html").read_text()
    assert html.startswith("<!DOCTYPE html>") and "data:image/png;base64," in html
    assert "src=\"http" not in html and "href=" not in html, "the report must need no other file"
    assert "PID: the 2 runs of largest RMS error" in html and "pid_phase_margin_deg" in html


BAD = [
    ('map = ["current=nope*1000", "position_measured=x_mm*0.001"]\n', None,
     '--map current=nope: the plant StiffStage has no variable "nope"; role current needs a Float64 or Float32 input'),
    ('plant_interface = "cs"\n', None,
     "--plant-interface cs: StiffStage offers no FMI 3.0 Co-Simulation interface"),
    ('plant_rtol = 2.0\n', None, "--plant-rtol 2: expected a finite number greater than 0 and less than 1"),
    ("", '"plant.m_carriage_kgg" = { values = [9.0] }\n',
     "[parameters]: unknown parameter 'plant.m_carriage_kgg' (did you mean 'plant.m_carriage_kg'"),
    ("", '"plant.x_mm" = { values = [1.0] }\n', "[parameters]: 'plant.x_mm' is not a parameter of StiffStage"),
    ("", '"controller.pid_crossover_frequency" = { values = [-3.0] }\n',
     "[parameters]: controller.pid_crossover_frequency = -3.0 is outside its valid range"),
    ("", "delta_A = { values = [0.1] }\n", "[parameters]: delta_A is defined on the project's plant"),
    ("", '"plant.m_carriage_kg" = { uniform = [9.0, 8.0] }\n', "empty range (uniform = [9.0, 8.0] needs lo < hi)"),
    ("noise_seeds = [1, 2]\n", None, "unknown key 'noise_seeds' (the plant's noise is one of its parameters"),
    ("", '"controller.algorithm" = { values = [1] }\n', "controller.algorithm is chosen by `controllers`"),
]


@pytest.mark.parametrize("extra,parameters,message", BAD)
def test_a_bad_study_is_refused_before_anything_runs(plants, tmp_path, extra, parameters, message):
    plant = plants["StiffStage", "me3"]
    text = spec_text(plant, "StiffStage", extra=extra, parameters=parameters, fixed="")
    if extra.startswith("map"):
        text = "\n".join(line for line in text.splitlines() if not line.startswith("map = [\"current=i")) + "\n"
    p = run_cli(tmp_path, text, "--serial", "--out", tmp_path / "out")
    assert p.returncode == 2, p.stdout + p.stderr
    assert message in p.stderr, p.stderr
    assert not (tmp_path / "out").exists()


def test_resume_and_the_run_timeout_as_for_the_testbed(plants, tmp_path):
    plant = plants["StiffStage", "me3"]
    text = spec_text(plant, "StiffStage")
    p = run_cli(tmp_path, text, "--serial", "--out", tmp_path / "out", "--quiet")
    assert p.returncode == 0, p.stdout + p.stderr
    csv_path = tmp_path / "out" / "sweep.csv"
    full = csv_path.read_bytes()
    lines = full.split(b"\n")
    csv_path.write_bytes(b"\n".join(lines[:4]) + b"\n" + lines[4][:20])  # three rows and a cut one
    p = run_cli(tmp_path, text, "--serial", "--out", tmp_path / "out", "--resume")
    assert p.returncode == 0, p.stdout + p.stderr
    assert "resuming: 3 of 8 runs already in" in p.stderr, p.stderr
    assert csv_path.read_bytes() == full
    other = text.replace("seed = 3", "seed = 4")
    p = run_cli(tmp_path, other, "--serial", "--out", tmp_path / "out", "--resume", name="other.toml")
    assert p.returncode == 2 and "row 1 (run 0): plant.m_carriage_kg = '" in p.stderr, p.stderr
    p = run_cli(tmp_path, text, "--serial", "--out", tmp_path / "slow", "--quiet", "--run-timeout", "0.001")
    assert p.returncode == 0, p.stdout + p.stderr
    rows = read_rows(tmp_path / "slow" / "sweep.csv")
    assert all(r["status"] == "failed" and "exceeded the time limit of 0.001 s per run" in r["message"] for r in rows)


def test_a_worker_killed_mid_study_costs_no_row(plants, cluster, tmp_path):
    """Last in this module: it takes one of the cluster's two workers down."""
    plant = plants["StiffStage", "me3"]
    text = spec_text(plant, "StiffStage", samples=30, stop=1.0,
                     parameters='"plant.m_carriage_kg" = { normal = [9.5, 0.5] }\n'
                                '"plant.f_flex_Hz" = { values = [1200.0, 1500.0] }\n')
    p = run_cli(tmp_path, text, "--serial", "--out", tmp_path / "serial", "--quiet")
    assert p.returncode == 0, p.stdout + p.stderr
    expected = (tmp_path / "serial" / "sweep.csv").read_text()
    out = tmp_path / "cluster"
    csv_path = out / "sweep.csv"
    p, at_kill = sweep_killing_a_worker(["--spec", tmp_path / "spec.toml", "--scheduler", cluster["address"], "--out",
                                         out, "--quiet"], tmp_path, csv_path, cluster)
    assert p.returncode == 0, p.stdout + p.stderr
    assert at_kill < 120, "the study ended before the worker was killed"
    assert csv_path.read_text() == expected
