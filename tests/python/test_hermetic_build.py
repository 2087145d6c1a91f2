"""The product builds and runs with what the README says a machine needs, and nothing more.

``tests/hermetic_build.sh`` clones the repository afresh and, in a private mount namespace
that hides cmake, llvm-config, clang, bindgen, pkg-config, every libclang and the LLVM
folders, runs the main job (its output must be the README's block), ``wafer-fmu simulate
--plant`` with a Model-Exchange-only plant that has state events, time events and a step
event (StickSlipStage, FMI 2.0 Model Exchange, built from ``tests/plants``) and ``pip
install .`` into a new virtualenv, whose ``closed_loop()`` must equal the command bit for bit.

It needs root and ``unshare`` (util-linux): CI has both; elsewhere the test says why it
skips. It takes a build from clean (a few minutes).
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest

import foreign_plants as fp
from conftest import missing

REPO = Path(__file__).resolve().parents[2]
SCRIPT = REPO / "tests" / "hermetic_build.sh"


def _unavailable() -> str | None:
    if shutil.which("unshare") is None:
        return "no unshare (util-linux)"
    if os.geteuid() != 0:
        return "not root: a private mount namespace needs CAP_SYS_ADMIN"
    p = subprocess.run(["unshare", "-m", "true"], capture_output=True, text=True)
    if p.returncode != 0:
        return f"unshare -m is not permitted here: {p.stderr.strip()}"
    return None


def test_builds_and_runs_without_cmake_or_libclang(tmp_path):
    why = _unavailable()
    if why:
        missing(f"{why} (CI runs this test as root with util-linux)")
    plant = fp.build("StickSlipStage", "me2", tmp_path)
    p = subprocess.run(["bash", str(SCRIPT), str(plant), *fp.map_args("StickSlipStage")],
                       capture_output=True, text=True, timeout=3000)
    out = p.stdout + p.stderr
    print(out)
    assert p.returncode == 0, out[-6000:]
    assert "checked: cmake does not run, no libclang loads" in out
    assert "the main job printed the README's block" in out
    assert "FMI 2.0 Model Exchange (integrated by DOPRI5 / DOP853 / Radau IIA" in out
    assert "closed_loop() with the plant equals the command's" in out
    assert p.stdout.rstrip().endswith("hermetic build: passed"), out[-6000:]
