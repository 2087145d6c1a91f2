"""Invocations of the command line against one running cluster (a ``dask scheduler`` and two
``dask worker`` processes on loopback) reuse what the workers hold, by content:

* the second invocation finds the package already on the workers (not sent again), the
  archive extracted on both and their FMU children running (none started), and writes the
  serial sweep.csv, byte for byte, as the first did;
* an FMU child killed between invocations is started again by the next one, which still
  writes the serial file;
* a different archive under the same path and file name (exported with another Coulomb
  friction) is not taken for the first: it is extracted anew, gives its own results (those
  of a serial sweep of it, not those of the first archive), and the first archive's
  children are ended.
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess

import pytest

from conftest import wafer_bin  # noqa: F401

from sweep_support import SPEC16, cli, cluster, testbed, wait_for  # noqa: F401

from wafer_sweep.engine import digest_of  # noqa: E402
from wafer_sweep.worker import installed  # noqa: E402

REUSE = re.compile(r"FMU archive ([0-9a-f]{16}) \(SHA-256\): already extracted on (\d+) of (\d+) workers, "
                   r"(\d+) FMU children of it running; (\d+) started")


def invoke(args, cwd):
    p = cli(args, cwd=cwd, timeout=300)
    assert p.returncode == 0, p.stdout + p.stderr
    return p.stdout


def reuse(stdout: str) -> dict:
    hit = REUSE.search(stdout)
    assert hit, stdout
    digest, held, workers, running, started = hit.groups()
    return {"digest": digest, "held": int(held), "workers": int(workers), "running": int(running),
            "started": int(started)}


def held(address: str, digest: str) -> dict:
    """What each worker holds of the archive (worker.installed, run on the workers)."""
    from dask.distributed import Client

    with Client(address, timeout=30) as c:
        return c.run(installed, digest)


@pytest.fixture
def spec16(tmp_path):
    path = tmp_path / "spec16.toml"
    path.write_text(SPEC16)
    return path


def test_second_invocation_reuses_archive_and_children(testbed, cluster, spec16, tmp_path):
    address = cluster["address"]
    invoke(["--spec", spec16, "--fmu", testbed, "--serial", "--out", tmp_path / "serial", "--quiet"], tmp_path)
    expected = (tmp_path / "serial" / "sweep.csv").read_bytes()

    outs = []
    for k in range(3):
        out = tmp_path / f"cluster{k}"
        outs.append(invoke(["--spec", spec16, "--fmu", testbed, "--scheduler", address, "--out", out, "--quiet"], tmp_path))
        assert (out / "sweep.csv").read_bytes() == expected, f"invocation {k + 1}"
        if k == 1:  # between the second and the third: one worker's FMU child dies
            children = [pid for h in held(address, digest_of(testbed.read_bytes())).values() for pid in h["children"]]
            assert len(children) == 2, children
            os.kill(children[0], signal.SIGKILL)
            wait_for(lambda: not os.path.exists(f"/proc/{children[0]}") or
                     open(f"/proc/{children[0]}/stat").read().split(")")[1].split()[0] == "Z", 30, "the child to die")

    first, second, third = map(reuse, outs)
    assert first["digest"] == digest_of(testbed.read_bytes())[:16]
    assert "package wafer_sweep: sent to the workers" in outs[0] or first["held"] == 2, outs[0]
    assert first["started"] == 2 - first["running"]  # each worker runs its FMU child
    # The second invocation: everything was there already.
    assert "package wafer_sweep: this version already on the workers (not sent)" in outs[1], outs[1]
    assert second == {"digest": first["digest"], "held": 2, "workers": 2, "running": 2, "started": 0}, outs[1]
    # The third: the killed child was started again, the other one kept.
    assert third == {"digest": first["digest"], "held": 2, "workers": 2, "running": 1, "started": 1}, outs[2]


def test_changed_archive_with_same_name_is_not_reused(testbed, cluster, spec16, wafer_bin, tmp_path):  # noqa: F811
    address = cluster["address"]
    # Another testbed: the same model exported with another Coulomb friction (a start value
    # the binary reads from the archive's resources); placed under the same file name.
    config = tmp_path / "friction.toml"
    config.write_text("[plant]\ncoulomb_friction = 2.0\n")
    p = subprocess.run([str(wafer_bin), "export", "--config", str(config), "--out", str(tmp_path / "export")],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stdout + p.stderr
    other = tmp_path / "export" / "WaferStageTestbed.fmu"
    assert other.read_bytes() != testbed.read_bytes()
    here = tmp_path / "fmu" / "WaferStageTestbed.fmu"
    here.parent.mkdir()

    def sweep(archive, name, serial=False):
        shutil.copyfile(archive, here)
        mode = ["--serial"] if serial else ["--scheduler", address]
        stdout = invoke(["--spec", spec16, "--fmu", here, *mode, "--out", tmp_path / name, "--quiet"], tmp_path)
        return stdout, (tmp_path / name / "sweep.csv").read_bytes()

    _, serial_first = sweep(testbed, "serial-first", serial=True)
    _, serial_other = sweep(other, "serial-other", serial=True)
    assert serial_other != serial_first  # the other friction gives other errors

    sweep(testbed, "first")  # the first archive on the cluster, extracted, children running
    out_first, csv_first = sweep(testbed, "first-again")
    assert reuse(out_first)["held"] == 2 and csv_first == serial_first, out_first

    out_other, csv_other = sweep(other, "other")
    r = reuse(out_other)
    assert r["digest"] == digest_of(other.read_bytes())[:16] != digest_of(testbed.read_bytes())[:16]
    assert r["held"] == 0 and r["running"] == 0 and r["started"] == 2, out_other
    assert csv_other == serial_other  # its own results, not the first archive's
    # The first archive's FMU children were ended when the other one's started.
    assert all(h["children"] == [] for h in held(address, digest_of(testbed.read_bytes())).values())
