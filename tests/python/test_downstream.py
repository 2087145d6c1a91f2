"""The downstream example (``downstream/``): a design team's test suite that depends on the
package only. The wheel that tests/run.sh built (``$WAFER_FMU_WHEEL``) is installed into a
new virtualenv outside the repository, with the example's requirements pinned by
``tests/python/requirements.txt``, and the example's tests run there with pytest, from a
copy of the example outside the repository: they pass; with a tolerance tightened below
what the loop achieves they fail, with the control engineer's message.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from conftest import REPO

EXAMPLE = REPO / "downstream"


def wheel() -> Path:
    path = os.environ.get("WAFER_FMU_WHEEL")
    assert path and Path(path).is_file(), \
        f"WAFER_FMU_WHEEL={path!r}: no wheel (tests/run.sh builds it with maturin and sets it)"
    return Path(path)


@pytest.fixture(scope="module")
def team_venv():
    root = Path(tempfile.mkdtemp(prefix="wafer-fmu-downstream-"))
    assert REPO not in root.parents
    venv = root / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=300)
    py = venv / "bin" / "python"
    p = subprocess.run([str(py), "-m", "pip", "install", "--quiet", "--disable-pip-version-check",
                        str(wheel()), "-c", str(REPO / "tests" / "python" / "requirements.txt"),
                        "-r", str(EXAMPLE / "requirements.txt")],
                       capture_output=True, text=True, timeout=1200, cwd=root)
    assert p.returncode == 0, p.stdout + p.stderr
    yield root, py
    shutil.rmtree(root, ignore_errors=True)


def run_suite(root: Path, py: Path, name: str, edit=None) -> subprocess.CompletedProcess:
    suite = root / name
    shutil.copytree(EXAMPLE, suite, ignore=shutil.ignore_patterns("__pycache__", ".pytest_cache"))
    if edit:
        f = suite / "tests" / "test_stage.py"
        f.write_text(edit(f.read_text()))
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "LD_PRELOAD", "VIRTUAL_ENV")}
    env["WAFER_FMU_CACHE"] = str(root / "cache")
    return subprocess.run([str(py), "-m", "pytest", "-q", "-p", "no:cacheprovider"], cwd=suite, env=env,
                          capture_output=True, text=True, timeout=1200)


def test_the_installed_package_is_the_wheel_not_the_repository(team_venv):
    root, py = team_venv
    p = subprocess.run([str(py), "-c", "import wafer_fmu, wafer_sweep; print(wafer_fmu.__file__); "
                        "print(wafer_sweep.__file__)"], capture_output=True, text=True, cwd=root)
    assert p.returncode == 0, p.stderr
    for line in p.stdout.split():
        assert Path(line).is_relative_to(root / "venv"), line


def test_the_downstream_suite_passes(team_venv):
    root, py = team_venv
    p = run_suite(root, py, "as-is")
    assert p.returncode == 0, p.stdout + p.stderr
    assert re.search(r"\b1[0-9] passed\b", p.stdout), p.stdout


def test_the_downstream_suite_fails_when_a_tolerance_is_tightened(team_venv):
    root, py = team_venv
    def tighten(text: str) -> str:
        edited = text.replace('"ANN_FSA": 1.0}', '"ANN_FSA": 0.5}')
        assert edited != text, "the example's ANN-FSA limit is no longer 1.0 um"
        return edited

    p = run_suite(root, py, "tightened", tighten)
    assert p.returncode == 1, p.stdout + p.stderr
    assert re.search(r"2 failed, \d+ passed", p.stdout), p.stdout
    assert re.search(r"ANN_FSA, Case 2: RMS \d\.\d\d um > 0\.50 um allowed, peak at t = \d+\.\d{3} s in the "
                     r"(acceleration|deceleration) phase", p.stdout), p.stdout
    # The report is the engineer's: the test's own line, not the plugin's frames, and a run
    # in one line, not its arrays.
    assert "wafer_fmu/pytest_plugin.py" not in p.stdout and "wafer_fmu/assertions.py" not in p.stdout, p.stdout
    assert "array(" not in p.stdout and max(map(len, p.stdout.splitlines())) < 400, p.stdout
