"""The installed Python package (``pip install .``: pyproject.toml, maturin, the extension
``wafer_fmu._native``): version, archives from any directory, console scripts, and
``closed_loop()`` in the native master in process, equal bit for bit to ``wafer-fmu
simulate`` and to the fmpy loop, with Python exceptions, Ctrl-C and progress.

tests/run.sh builds the wheel and installs it into the virtualenv first; the tests fail
(never skip) without the extension.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import textwrap
import time
import tomllib
import zipfile
from pathlib import Path

import numpy as np
import pytest

from conftest import REPO, bin_path, tool

import wafer_fmu
from wafer_fmu import assertions

ALGORITHMS = ("PID", "SMC", "FOSTA", "ANN_FSA")
FOREIGN_MAP = {"current": "F*33.2554", "position_measured": "x_meas_mm*0.001", "position": "x_mm*0.001"}
HERE = Path(__file__).resolve().parent


def clean_env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "LD_PRELOAD")}
    env.update(extra)
    return env


@pytest.fixture(scope="module")
def pkg_fmus(tmp_path_factory) -> dict[str, Path]:
    """The package's FMI 2.0 archives, exported into a cache of this test run."""
    os.environ["WAFER_FMU_CACHE"] = str(tmp_path_factory.mktemp("cache"))
    return wafer_fmu.archives(2)


@pytest.fixture(scope="module")
def foreign_stage(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("pkg-foreign")
    (d / "foreign_stage.py").write_text((HERE / "foreign_stage.py").read_text())
    p = subprocess.run([tool("pythonfmu"), "build", "-f", "foreign_stage.py", "-d", str(d),
                        "--no-external-tool"], cwd=d, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stdout + p.stderr
    return d / "ForeignStage.fmu"


def cli_trace(fmus_dir: Path, plant: Path, map_: dict[str, str], settings: list[str], tmp: Path,
              env: dict[str, str] | None = None, stop: float | None = None) -> dict[str, np.ndarray]:
    csv = tmp / "cli.csv"
    cmd = [str(bin_path()), "simulate", "--fmus", str(fmus_dir), "--plant", str(plant), "--csv", str(csv)]
    for role, target in map_.items():
        cmd += ["--map", f"{role}={target}"]
    cmd += settings
    if stop is not None:
        cmd += ["--stop", repr(stop)]
    p = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
    assert p.returncode == 0, p.stderr
    data = np.loadtxt(csv, delimiter=",", skiprows=1, ndmin=2)
    return {c: data[:, i] for i, c in enumerate(wafer_fmu.COLUMNS)}


def test_the_extension_is_there():
    from wafer_fmu import _native  # noqa: F401  (run tests/run.sh: it builds and installs the package)


def test_version_is_the_crates_and_the_archives_generation_tool(pkg_fmus):
    crate = tomllib.loads((REPO / "crates" / "wafer-fmu-py" / "Cargo.toml").read_text())["package"]["version"]
    lib = tomllib.loads((REPO / "Cargo.toml").read_text())["package"]["version"]
    assert wafer_fmu.__version__ == crate == lib
    for version in (2, 3):
        for model, path in wafer_fmu.archives(version).items():
            with zipfile.ZipFile(path) as z:
                xml = z.read("modelDescription.xml").decode()
            tool_ = re.search(r'generationTool="([^"]*)"', xml).group(1)
            assert tool_.startswith(f"wafer-fmu {wafer_fmu.__version__} "), (model, version, tool_)
            assert tool_ == wafer_fmu.GENERATION_TOOL


def test_archive_from_any_directory_without_the_repository(tmp_path):
    code = textwrap.dedent("""
        import sys, zipfile, wafer_fmu
        assert "python" not in {p.rsplit("/", 1)[-1] for p in sys.path}, sys.path
        for v in (2, 3):
            p = wafer_fmu.archive("WaferStageController", fmi_version=v)
            assert p.is_absolute() and p.is_file(), p
            names = zipfile.ZipFile(p).namelist()
            want = "binaries/linux64/WaferStageController.so" if v == 2 else \\
                "binaries/x86_64-linux/WaferStageController.so"
            assert want in names, names
        print(wafer_fmu.archive("WaferStagePlant"))
    """)
    p = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=300,
                       env=clean_env(WAFER_FMU_CACHE=str(tmp_path / "cache")))
    assert p.returncode == 0, p.stderr
    assert Path(p.stdout.strip()).is_file()


def test_the_package_is_typed_and_documented():
    root = Path(wafer_fmu.__file__).parent
    assert (root / "py.typed").is_file()
    for name in ("closed_loop", "fmpy_loop", "archive", "archives", "export"):
        f = getattr(wafer_fmu, name)
        assert f.__doc__, name
        assert "return" in f.__annotations__, name
    doc = wafer_fmu.closed_loop.__doc__
    for unit in ("[s]", "[m]", "[A]"):
        assert unit in doc, unit
    for name in ("assert_rms_below", "assert_peak_below", "figures"):
        assert "[um]" in getattr(wafer_fmu.assertions, name).__doc__ or "[s]" in getattr(
            wafer_fmu.assertions, name).__doc__, name


def test_console_scripts_are_installed():
    for script, args in (("wafer-sweep", ["--help"]), ("wafer-fmu", ["simulate", "--help"]),
                         ("wafer-fmu", ["export", "--help"])):
        p = subprocess.run([tool(script), *args], capture_output=True, text=True, timeout=120, env=clean_env())
        assert p.returncode == 0, (script, p.stderr)
    p = subprocess.run([tool("wafer-sweep"), "--help"], capture_output=True, text=True, env=clean_env())
    p2 = subprocess.run([sys.executable, "-m", "wafer_sweep.sweep", "--help"], capture_output=True, text=True,
                        env=clean_env(), cwd="/")
    options = lambda s: sorted(set(re.findall(r"--[a-z][a-z-]+", s)))  # noqa: E731
    assert options(p.stdout) == options(p2.stdout)


def test_console_wafer_fmu_simulate_writes_the_commands_csv_byte_for_byte(pkg_fmus, tmp_path):
    d = pkg_fmus["WaferStageController"].parent
    args = ["simulate", "--fmus", str(d), "--set", "controller.algorithm=FOSTA", "--stop", "1.5"]
    py = subprocess.run([tool("wafer-fmu"), *args, "--csv", str(tmp_path / "py.csv")], capture_output=True,
                        text=True, env=clean_env(), timeout=300)
    rs = subprocess.run([str(bin_path()), *args, "--csv", str(tmp_path / "rs.csv")], capture_output=True,
                        text=True, timeout=300)
    assert py.returncode == 0 and rs.returncode == 0, py.stderr + rs.stderr
    assert py.stdout == rs.stdout
    assert (tmp_path / "py.csv").read_bytes() == (tmp_path / "rs.csv").read_bytes()


def test_console_wafer_fmu_export_writes_archives(tmp_path):
    p = subprocess.run([tool("wafer-fmu"), "export", "--out", str(tmp_path), "--fmi-version", "2,3"],
                       capture_output=True, text=True, env=clean_env(), timeout=300)
    assert p.returncode == 0, p.stderr
    for v in ("fmi2", "fmi3"):
        assert sorted(x.name for x in (tmp_path / v).glob("*.fmu")) == sorted(f"{m}.fmu" for m in wafer_fmu.MODELS)


def test_console_wafer_fmu_is_the_rust_command(tmp_path):
    """The installed command parses and prints as the Rust binary: help of every
    subcommand byte for byte, and a usage error with the same message and status 2."""
    for args in (["--help"], ["run", "--help"], ["tune", "--help"], ["analyze", "--help"], ["export", "--help"],
                 ["simulate", "--help"], ["--version"]):
        py = subprocess.run([tool("wafer-fmu"), *args], capture_output=True, text=True, env=clean_env(),
                            timeout=120, cwd=tmp_path)
        rs = subprocess.run([str(bin_path()), *args], capture_output=True, text=True, timeout=120, cwd=tmp_path)
        assert (py.returncode, py.stdout) == (rs.returncode, rs.stdout) == (0, rs.stdout), (args, py.stderr)
    py = subprocess.run([tool("wafer-fmu"), "simulate", "--no-such-option"], capture_output=True, text=True,
                        env=clean_env(), timeout=120, cwd=tmp_path)
    rs = subprocess.run([str(bin_path()), "simulate", "--no-such-option"], capture_output=True, text=True,
                        timeout=120, cwd=tmp_path)
    assert py.returncode == rs.returncode == 2
    assert "--no-such-option" in py.stderr and py.stderr == rs.stderr


def test_console_wafer_fmu_tune_and_analyze_run_outside_the_repository(tmp_path):
    """tune (which exports the missing archives with the extension's FMU library) and
    analyze run from the installed package in an empty folder; the Rust binary on the
    same archives writes the same preset and the same analysis, byte for byte."""
    tune = ["tune", "--controller", "PID", "--iterations", "2", "--fmus", "dist"]
    py = subprocess.run([tool("wafer-fmu"), *tune, "--out", "py.toml"], capture_output=True, text=True,
                        env=clean_env(), timeout=600, cwd=tmp_path)
    assert py.returncode == 0, py.stderr
    assert sorted(x.name for x in (tmp_path / "dist").glob("*.fmu")) == sorted(f"{m}.fmu" for m in wafer_fmu.MODELS)
    rs = subprocess.run([str(bin_path()), *tune, "--out", "rs.toml"], capture_output=True, text=True, timeout=600,
                        cwd=tmp_path)
    assert rs.returncode == 0, rs.stderr
    assert (tmp_path / "py.toml").read_bytes() == (tmp_path / "rs.toml").read_bytes()
    assert "pid_crossover_frequency" in (tmp_path / "py.toml").read_text()
    for exe, out in ((tool("wafer-fmu"), "py"), (str(bin_path()), "rs")):
        p = subprocess.run([exe, "analyze", "--out", out], capture_output=True, text=True, timeout=600,
                           cwd=tmp_path, env=clean_env() if out == "py" else None)
        assert p.returncode == 0, p.stderr
    for name in ("analysis.md", "analysis.csv"):
        assert (tmp_path / "py" / name).read_bytes() == (tmp_path / "rs" / name).read_bytes(), name


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_closed_loop_equals_the_command_and_the_fmpy_loop_bit_for_bit(pkg_fmus, tmp_path, algorithm):
    ctrl, plant = pkg_fmus["WaferStageController"], pkg_fmus["WaferStagePlant"]
    values = {"controller.algorithm": algorithm, "plant.noise_seed": 3, "plant.disturbance_amplitude": 0.03}
    got = wafer_fmu.closed_loop(controller=ctrl, plant=plant, start_values=values)
    ours = {"current": "current", "position_measured": "position_measured", "position": "position"}
    want = cli_trace(ctrl.parent, plant, ours, ["--set", f"controller.algorithm={algorithm}",
                                                "--plant-set", "noise_seed=3",
                                                "--plant-set", "disturbance_amplitude=0.03"], tmp_path)
    assertions.assert_traces_equal(got, want)
    assertions.assert_traces_equal(got, wafer_fmu.fmpy_loop(controller=ctrl, plant=plant, start_values=values))
    assert len(got["time"]) == 6797


def test_a_pythonfmu_plant_runs_in_process_without_ld_preload(pkg_fmus, foreign_stage, tmp_path):
    assert "LD_PRELOAD" not in os.environ
    ctrl = pkg_fmus["WaferStageController"]
    got = wafer_fmu.closed_loop(controller=ctrl, plant=foreign_stage, map=FOREIGN_MAP, stop=2.0,
                                start_values={"controller.algorithm": "SMC"})
    ref = wafer_fmu.fmpy_loop(controller=ctrl, plant=foreign_stage, map=FOREIGN_MAP, stop=2.0,
                              start_values={"controller.algorithm": "SMC"})
    assertions.assert_traces_equal(got, ref)
    # The command, a process without Python, needs libpython preloaded.
    import site
    import sysconfig
    lib = Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("LDLIBRARY")
    env = {**os.environ, "LD_PRELOAD": str(lib), "PYTHONPATH": os.pathsep.join(site.getsitepackages())}
    want = cli_trace(ctrl.parent, foreign_stage, FOREIGN_MAP, ["--set", "controller.algorithm=SMC"], tmp_path,
                     env=env, stop=2.0)
    assertions.assert_traces_equal(got, want)


def test_bad_mappings_and_start_values_are_value_errors(pkg_fmus, foreign_stage):
    ctrl, plant = pkg_fmus["WaferStageController"], pkg_fmus["WaferStagePlant"]
    cases = [
        (dict(plant=foreign_stage, map={"current": "F*0"}), "factor"),
        (dict(plant=foreign_stage, map={"current": "nope"}), "has no variable 'nope'"),
        (dict(plant=plant, start_values={"controller.nope": 1}), "no parameter nope"),
        (dict(plant=plant, start_values={"controller.algorithm": "LQR"}), "LQR"),
        (dict(plant=plant, start_values={"plant.mass": -1.0}), "mass = -1 is out of range"),
        (dict(plant=foreign_stage, map=FOREIGN_MAP, start_values={"plant.m_kgg": 1.0}), "m_kgg"),
    ]
    for kwargs, words in cases:
        with pytest.raises(ValueError, match=re.escape(words)):
            wafer_fmu.closed_loop(controller=ctrl, stop=0.1, **kwargs)


def test_a_failing_fmu_raises_the_project_error_with_its_message_and_time(pkg_fmus, foreign_stage):
    with pytest.raises(wafer_fmu.WaferFmuError) as e:
        wafer_fmu.closed_loop(controller=pkg_fmus["WaferStageController"], plant=foreign_stage, map=FOREIGN_MAP,
                              stop=1.0, start_values={"plant.fail_after": 0.25})
    assert isinstance(e.value, RuntimeError)
    assert e.value.time == 0.25
    assert "stage hit its end stop at t = 0.25" in e.value.message
    with pytest.raises(wafer_fmu.WaferFmuError, match="not finite") as e:
        wafer_fmu.closed_loop(controller=pkg_fmus["WaferStageController"], plant=foreign_stage, map=FOREIGN_MAP,
                              stop=1.0, start_values={"plant.nan_after": 0.5})
    assert e.value.time is not None and 0.5 <= e.value.time <= 0.502


def test_progress_is_reported_and_a_callback_can_stop_the_run(pkg_fmus):
    seen: list[tuple[int, int]] = []
    kw = dict(controller=pkg_fmus["WaferStageController"], plant=pkg_fmus["WaferStagePlant"])
    wafer_fmu.closed_loop(progress=lambda k, n: seen.append((k, n)), **kw)
    assert seen[0] == (0, 6796) and seen[-1] == (6796, 6796) and len(seen) >= 10

    class Enough(Exception):
        pass

    def stop_at_half(k, n):
        if k >= n // 2:
            raise Enough(k)

    with pytest.raises(Enough):
        wafer_fmu.closed_loop(progress=stop_at_half, **kw)


def test_progress_line_on_stderr(pkg_fmus, tmp_path):
    code = (f"import wafer_fmu; wafer_fmu.closed_loop(controller={str(pkg_fmus['WaferStageController'])!r}, "
            f"plant={str(pkg_fmus['WaferStagePlant'])!r}, progress=True)")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, timeout=300,
                       env=clean_env(WAFER_FMU_CACHE=os.environ["WAFER_FMU_CACHE"]))
    assert p.returncode == 0, p.stderr
    assert "t = 6.796 s of 6.796 s (100.0 %)" in p.stderr


@pytest.mark.parametrize("kind", ["ours", "pythonfmu"])
def test_ctrl_c_stops_a_long_run(pkg_fmus, foreign_stage, tmp_path, kind):
    # A pythonfmu plant runs Python code in its doStep: Ctrl-C must stop the loop, not the plant.
    plant, map_ = (pkg_fmus["WaferStagePlant"], None) if kind == "ours" else (foreign_stage, FOREIGN_MAP)
    code = textwrap.dedent(f"""
        import sys, time, wafer_fmu
        print("start", flush=True)
        t0 = time.monotonic()
        try:
            wafer_fmu.closed_loop(controller={str(pkg_fmus['WaferStageController'])!r},
                                  plant={str(plant)!r}, map={map_!r}, stop=10000.0)
        except KeyboardInterrupt:
            print(f"interrupted after {{time.monotonic() - t0:.2f}} s", flush=True)
            sys.exit(3)
        sys.exit(0)
    """)
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         cwd=tmp_path, env=clean_env(WAFER_FMU_CACHE=os.environ["WAFER_FMU_CACHE"]))
    assert p.stdout.readline().strip() == "start"
    time.sleep(1.5)
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=60)
    assert p.returncode == 3, (out, err)
    assert "interrupted after" in out


def test_assertion_messages_speak_micrometres_seconds_and_phases():
    t = np.arange(0.0, 1.0005, 1e-3)
    ref = np.where(t < 0.5, 0.5 * t ** 2, 0.125 + 0.5 * (t - 0.5))  # accelerate, then constant velocity
    err = 2.31e-6 * np.sqrt(2) * np.sin(2 * np.pi * 5 * t)
    err[412] = 6e-6
    trace = {"time": t, "reference": ref, "measured": ref + err, "position": ref + err, "error": err,
             "current": np.zeros_like(t)}
    with pytest.raises(AssertionError) as e:
        assertions.assert_rms_below(trace, 2.0)
    msg = str(e.value)
    assert re.fullmatch(r"RMS 2\.3\d um > 2\.00 um allowed, peak at t = 0\.412 s in the acceleration phase "
                        r"\(6\.00 um\)", msg), msg
    with pytest.raises(AssertionError, match=r"peak 6\.00 um > 5\.00 um allowed at t = 0\.412 s in the "
                                             r"acceleration phase"):
        assertions.assert_peak_below(trace, 5.0)
    assert assertions.assert_rms_below(trace, 3.0).peak_time == pytest.approx(0.412)
    trace["error"] = err.copy()
    trace["error"][800] = 9e-6
    assert assertions.figures(trace).peak_phase == "constant-velocity phase"


def test_wafer_sweep_uses_the_packages_testbed_when_the_spec_names_none(tmp_path):
    spec = "\n".join(line for line in (REPO / "python" / "specs" / "default.toml").read_text().splitlines()
                     if not line.startswith("fmu ="))
    (tmp_path / "study.toml").write_text(spec)
    p = subprocess.run([tool("wafer-sweep"), "--spec", "study.toml", "--check"], cwd=tmp_path, capture_output=True,
                       text=True, timeout=300, env=clean_env(WAFER_FMU_CACHE=str(tmp_path / "cache")))
    assert p.returncode == 0, p.stdout + p.stderr
    assert "484" in p.stdout, p.stdout
