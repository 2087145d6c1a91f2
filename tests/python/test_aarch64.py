"""aarch64-linux binaries: `wafer-fmu export --fmi-version 3 --platforms linux64,aarch64-linux`
puts the library cross-compiled for aarch64-unknown-linux-gnu into every FMI 3.0 archive as
binaries/aarch64-linux/<id>.so, and an aarch64 build of the native host
(examples/loop_trace.rs) runs the FMI 3.0 closed loop from those archives under qemu-user
with the x86_64 build's results.

FMI 2.0 names no aarch64 platform (its folders are linux32, linux64, win32, win64 and
darwin64); as the Modelica Reference-FMUs do, the exporter puts aarch64 binaries into FMI 3.0
archives only, and refuses aarch64-linux when no FMI 3.0 archive is exported. An FMI 2.0 host
on aarch64-linux looks under binaries/aarch64-linux/ (never linux64/, which holds x86-64
binaries) and says so when the archive has none.

What is needed, and what happens without it (each a skip that states the missing tool, and a
failure under CI=true, where .ci/run installs them all; a build or run that fails is a
failure):

* the Rust target (``rustup target add aarch64-unknown-linux-gnu``) and Debian's
  ``gcc-aarch64-linux-gnu`` and ``libc6-dev-arm64-cross`` (the linker of .cargo/config.toml,
  readelf and nm, the aarch64 C library): the fixture builds the library and the aarch64 host
  itself (``cargo build --release -p wafer-fmu --lib --example loop_trace --target
  aarch64-unknown-linux-gnu``), a no-op when they are up to date;
* ``qemu-aarch64`` (Debian's ``qemu-user``, or ``qemu-aarch64-static`` of
  ``qemu-user-static``), run as ``qemu-aarch64 -L /usr/aarch64-linux-gnu``, for the closed loop.

The comparison: the same loop (full scan, 6796 steps of 1 ms, noise seed 3) through the
x86_64-linux and the aarch64-linux binaries of the same FMI 3.0 archives, each driven by the
same host built for its platform. Rust contracts no multiply and add into a fused
multiply-add unless asked (`mul_add`, which the code does not call), so the arithmetic is the
same IEEE double arithmetic on both; f64::sin, cos, exp, exp_m1, ln, ln_1p, powf and tanh call
glibc's libm (2.36 on both sides here: Debian 12's x86_64 glibc and its arm64 cross glibc, which
qemu runs), whose last bits could differ between architectures. Measured: they do not; every
column of every algorithm's trace is equal bit for bit, which the test asserts.
"""

import os
import re
import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from conftest import ALGORITHMS, ARCHIVES, COLUMNS, MODELS, REPO, load_csv, missing

TARGET = "aarch64-unknown-linux-gnu"
A64_RELEASE = REPO / "target" / TARGET / "release"
A64_LIBRARY = A64_RELEASE / "libwafer_fmu.so"
A64_HOST = A64_RELEASE / "examples" / "loop_trace"
X64_LIBRARY = REPO / "target" / "release" / "libwafer_fmu.so"
X64_HOST = REPO / "target" / "release" / "examples" / "loop_trace"
CROSS_GCC = "aarch64-linux-gnu-gcc"
CROSS_READELF = "aarch64-linux-gnu-readelf"
CROSS_NM = "aarch64-linux-gnu-nm"
SYSROOT = Path("/usr/aarch64-linux-gnu")
SEED = 3

# The shared libraries a Linux system has: the C library, libm, the dynamic loader and
# libgcc's unwinder (the linux64 binary needs the same ones).
SYSTEM_LIBRARIES = {"libc.so.6", "libm.so.6", "libgcc_s.so.1", "ld-linux-aarch64.so.1"}


def run(cmd, timeout=600, **kw):
    return subprocess.run([str(c) for c in cmd], capture_output=True, text=True, timeout=timeout, **kw)


def aarch64_target_installed() -> bool:
    p = run(["rustc", "--print", "sysroot"])
    assert p.returncode == 0, p.stderr
    return (Path(p.stdout.strip()) / "lib" / "rustlib" / TARGET / "lib").is_dir()


@pytest.fixture(scope="module")
def aarch64_build():
    """Builds the aarch64 library and host; skips when the cross toolchain is missing."""
    if not aarch64_target_installed():
        missing(f"Rust target {TARGET} not installed (rustup target add {TARGET})")
    for tool in (CROSS_GCC, CROSS_READELF, CROSS_NM):
        if shutil.which(tool) is None:
            missing(f"{tool} not found (apt-get install gcc-aarch64-linux-gnu)")
    if not (SYSROOT / "lib" / "libc.so.6").is_file():
        missing(f"no aarch64 C library under {SYSROOT} (apt-get install libc6-dev-arm64-cross)")
    p = run(["cargo", "build", "--release", "-p", "wafer-fmu", "--lib", "--example", "loop_trace", "--target", TARGET],
            cwd=REPO, timeout=3000)
    assert p.returncode == 0, f"cross build failed:\n{p.stderr[-4000:]}"
    assert A64_LIBRARY.is_file() and A64_HOST.is_file()
    return A64_LIBRARY


@pytest.fixture(scope="module")
def x64_host():
    p = run(["cargo", "build", "--release", "--lib", "--example", "loop_trace"], cwd=REPO, timeout=3000)
    assert p.returncode == 0, p.stderr[-4000:]
    return X64_HOST


@pytest.fixture(scope="module")
def archives(aarch64_build, wafer_bin, tmp_path_factory):
    """`export --fmi-version 2,3 --platforms linux64,aarch64-linux`: (FMI 2.0 folder, FMI 3.0
    folder, the exporter's stderr)."""
    out = tmp_path_factory.mktemp("aarch64_fmus")
    p = run([wafer_bin, "export", "--fmi-version", "2,3", "--platforms", "linux64,aarch64-linux",
             "--aarch64-library", aarch64_build, "--out", out])
    assert p.returncode == 0, p.stdout + p.stderr
    return out / "fmi2", out / "fmi3", p.stderr


def find_qemu():
    for name in ("qemu-aarch64", "qemu-aarch64-static"):
        if shutil.which(name):
            return shutil.which(name)
    return None


@pytest.fixture(scope="module")
def qemu(aarch64_build):
    """The qemu-user command prefix that runs the aarch64 host."""
    q = find_qemu()
    if q is None:
        missing("qemu-aarch64 not found (apt-get install qemu-user)")
    cmd = [q, "-L", str(SYSROOT)]
    probe = run([*cmd, A64_HOST], timeout=300)
    assert "usage: loop_trace" in probe.stdout + probe.stderr, \
        f"the aarch64 host does not start under {q}:\n{probe.stderr[-3000:]}"
    print(f"\nqemu: {q} ({run([q, '--version']).stdout.splitlines()[0]})")
    return cmd


def test_fmi3_archives_carry_the_aarch64_library_and_validate(archives, aarch64_build):
    from fmpy.validation import validate_fmu

    _, fmi3, _ = archives
    lib = aarch64_build.read_bytes()
    for model in ARCHIVES:
        archive = fmi3 / f"{model}.fmu"
        with zipfile.ZipFile(archive) as z:
            assert z.read(f"binaries/aarch64-linux/{model}.so") == lib, f"{model}: aarch64 binary differs from {aarch64_build}"
            assert f"binaries/x86_64-linux/{model}.so" in z.namelist(), model
            doc = z.read("documentation/index.html").decode()
            assert f"binaries/aarch64-linux/{model}.so" in doc and "--platforms linux64,win64,aarch64-linux" in doc, model
        assert validate_fmu(str(archive)) == [], model


def test_fmi2_archives_carry_no_aarch64_binary_and_the_exporter_says_why(archives, wafer_bin, aarch64_build, tmp_path):
    fmi2, _, stderr = archives
    assert "the FMI 2.0 archives carry no aarch64-linux binary" in stderr, stderr
    for model in ARCHIVES:
        with zipfile.ZipFile(fmi2 / f"{model}.fmu") as z:
            folders = {n.split("/")[1] for n in z.namelist() if n.startswith("binaries/")}
            assert folders == {"linux64"}, f"{model}: {folders}"
            doc = z.read("documentation/index.html").decode()
            assert "FMI 2.0 names no folder for aarch64-linux" in doc, model
    # FMI 2.0 alone: refused before any file is written, naming the way out.
    out = tmp_path / "fmi2_only"
    p = run([wafer_bin, "export", "--platforms", "linux64,win64,aarch64-linux", "--aarch64-library", aarch64_build,
             "--out", out])
    assert p.returncode != 0
    assert "FMI 2.0 names no binaries folder for aarch64-linux" in p.stderr and "--fmi-version 3" in p.stderr, p.stderr
    assert not out.exists() or not any(out.iterdir())


def test_the_library_is_an_aarch64_shared_object_of_system_libraries_exporting_the_fmi_api(aarch64_build):
    header = run([CROSS_READELF, "-h", aarch64_build])
    assert header.returncode == 0, header.stderr
    assert re.search(r"Type:\s+DYN", header.stdout) and re.search(r"Machine:\s+AArch64", header.stdout), header.stdout
    dynamic = run([CROSS_READELF, "-d", aarch64_build])
    assert dynamic.returncode == 0, dynamic.stderr
    needed = set(re.findall(r"\(NEEDED\)\s+Shared library: \[(\S+)\]", dynamic.stdout))
    assert needed and needed <= SYSTEM_LIBRARIES, f"needs libraries beyond the system's: {sorted(needed - SYSTEM_LIBRARIES)}"

    def fmi_symbols(nm, lib):
        p = run([nm, "-D", "--defined-only", lib])
        assert p.returncode == 0, p.stderr
        return {line.split()[-1] for line in p.stdout.splitlines() if line.split()[-1].startswith(("fmi2", "fmi3"))}

    linux = fmi_symbols("nm", X64_LIBRARY)
    assert len({f for f in linux if f.startswith("fmi3")}) == 75, "fmi3Functions.h has 75 functions"
    exported = fmi_symbols(CROSS_NM, aarch64_build)
    assert exported == linux, f"missing {linux - exported}, extra {exported - linux}"


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_fmi3_closed_loop_under_qemu_equals_x86_64(algorithm, archives, qemu, x64_host, tmp_path):
    fmi2, fmi3, _ = archives
    args = ["--algorithm", algorithm, "--seed", str(SEED)]
    x64_csv, a64_csv, fmi2_csv = tmp_path / "x86_64.csv", tmp_path / "aarch64.csv", tmp_path / "linux64_fmi2.csv"
    p = run([x64_host, fmi3, x64_csv, *args])
    assert p.returncode == 0, p.stdout + p.stderr
    assert "platform=linux64" in p.stdout, p.stdout
    q = run([*qemu, A64_HOST, fmi3, a64_csv, *args], timeout=600)
    assert q.returncode == 0, f"under qemu ({q.returncode}):\n{q.stdout}\n{q.stderr[-3000:]}"
    # The host picked its platform's folders (FMI 2.0: aarch64-linux too, see the module doc).
    assert "platform=aarch64-linux" in q.stdout, q.stdout
    x64, a64 = load_csv(x64_csv), load_csv(a64_csv)
    assert len(x64["time"]) == len(a64["time"]) == 6797
    devs = {}
    for col in COLUMNS:
        assert np.all(np.isfinite(a64[col])), col
        devs[col] = float(np.max(np.abs(a64[col] - x64[col])))
    print(f"\n{algorithm}: max |aarch64 - x86_64| " + ", ".join(f"{c} {d:.3e}" for c, d in devs.items()))
    # docs/exporting.md: every column bit for bit (module doc: same IEEE arithmetic, no
    # fused multiply-add, and glibc's libm gave the same bits on both).
    for col in COLUMNS:
        assert np.array_equal(a64[col], x64[col]), f"{algorithm} {col}: aarch64 differs from x86_64 by {devs[col]:.3e}"
    assert a64_csv.read_bytes() == x64_csv.read_bytes()
    # And so the FMI 2.0 linux64 loop of the same export (FMI 3.0 equals FMI 2.0 bit for bit,
    # crates/wafer-fmu-tools/tests/master_fmi3.rs).
    p = run([x64_host, fmi2, fmi2_csv, *args])
    assert p.returncode == 0, p.stdout + p.stderr
    assert fmi2_csv.read_bytes() == a64_csv.read_bytes(), f"{algorithm}: the FMI 2.0 linux64 trace differs"


def test_an_aarch64_host_refuses_fmi2_archives_naming_the_folder_it_expected(archives, qemu, tmp_path):
    fmi2, _, _ = archives
    q = run([*qemu, A64_HOST, fmi2, tmp_path / "never.csv"], timeout=300)
    assert q.returncode != 0, q.stdout
    assert "expected binaries/aarch64-linux/" in q.stderr and "it has binaries for: linux64" in q.stderr, q.stderr
    assert "FMI 2.0 names no folder for aarch64-linux" in q.stderr, q.stderr
    assert not (tmp_path / "never.csv").exists()
