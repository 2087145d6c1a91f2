"""Every Python block of README.md and of the guides in docs/ runs as written (against the
archives under test)."""

from __future__ import annotations

import os
import re
import subprocess
import sys

from conftest import REPO, dist_dir


def documentation() -> str:
    """README.md and every page of docs/, in one text."""
    pages = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
    return "\n".join(p.read_text() for p in pages)


def python_blocks(text: str | None = None) -> list[str]:
    """The Python blocks of ``text`` (default: the whole documentation)."""
    return re.findall(r"```python\n(.*?)```", documentation() if text is None else text, flags=re.S)


def test_readme_has_python_examples():
    assert python_blocks((REPO / "README.md").read_text()), "README.md lost its fmpy example"
    assert len(python_blocks()) >= 2, "docs/python.md lost its closed_loop example"


def test_readme_python_examples_run(tmp_path):
    for i, block in enumerate(python_blocks()):
        code = block.replace('"dist/', f'"{dist_dir()}/')
        script = tmp_path / f"readme_{i}.py"
        script.write_text(code)
        env = {**os.environ, "PYTHONPATH": str(REPO / "python")}  # as the README says: PYTHONPATH=python
        p = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120, cwd=tmp_path,
                           env=env)
        assert p.returncode == 0, f"README block {i} failed:\n{p.stdout}\n{p.stderr}"
        numbers = [float(x) for x in re.findall(r"[-+]?\d+\.\d*(?:e[-+]?\d+)?", p.stdout)]
        if '["current"]' in block:
            # The examples that print the first currents: 0 at t = 0 (one-sample delay), then non-zero.
            assert numbers and numbers[0] == 0.0 and any(abs(x) > 0 for x in numbers[1:]), p.stdout
        else:
            # The loaded loop's lines: a mass, then the RMS error of that run, micrometres.
            lines = [line.split() for line in p.stdout.splitlines()]
            assert len(lines) == 3 and all(0 < float(f[1]) < 1e-4 for f in lines), p.stdout
