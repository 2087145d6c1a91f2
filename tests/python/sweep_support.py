"""What the sweep tests share: the package on the path, the 16-run study, a spec from its
text, the command line, and the testbed archive under test."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from conftest import REPO, dist_dir

PYTHON_DIR = REPO / "python"
if str(PYTHON_DIR) not in sys.path:
    sys.path.insert(0, str(PYTHON_DIR))

from wafer_sweep.spec import parse_spec  # noqa: E402

# 4 controllers x 2 grid values x 2 Monte-Carlo samples = 16 runs.
SPEC16 = """
controllers = ["PID", "SMC", "FOSTA", "ANN-FSA"]
samples = 2
seed = 7

[parameters]
delta_A = { values = [-0.5, 0.5] }
delta_B = { uniform = [-0.5, 0.5] }

[fixed]
plant.disturbance_amplitude = 0.03
"""


@pytest.fixture(scope="module")
def testbed():
    path = dist_dir() / "WaferStageTestbed.fmu"
    assert path.is_file(), f"missing {path} (set WAFER_FMU_DIST or run the export)"
    return path


def spec_of(text: str, testbed):
    import tomllib

    return parse_spec(tomllib.loads(text), fmu=testbed)


def cli(args, cwd, timeout=120):
    env = dict(os.environ, PYTHONPATH=str(PYTHON_DIR))
    return subprocess.run([sys.executable, "-m", "wafer_sweep.sweep", *map(str, args)], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=timeout)
