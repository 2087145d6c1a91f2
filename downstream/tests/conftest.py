"""Our plant for the wafer-fmu fixtures: exported from plant/team_stage.py with pythonfmu
once per session. The mapping and Case 2 are in pyproject.toml."""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent


@pytest.fixture(scope="session")
def wafer_plant(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("plant")
    shutil.copy(HERE.parent / "plant" / "team_stage.py", out / "team_stage.py")
    exe = Path(sys.executable).with_name("pythonfmu")
    p = subprocess.run([str(exe if exe.exists() else "pythonfmu"), "build", "-f", "team_stage.py", "-d", str(out),
                        "--no-external-tool"], cwd=out, capture_output=True, text=True)
    assert p.returncode == 0, f"pythonfmu build failed:\n{p.stdout}\n{p.stderr}"
    return out / "TeamStage.fmu"
