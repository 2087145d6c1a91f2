"""win64 binaries: `wafer-fmu export --platforms linux64,win64` puts the library
cross-compiled for x86_64-pc-windows-gnu into every archive as binaries/win64/<id>.dll,
and a Windows build of a native host (examples/loop_trace.rs) runs the closed loop from
those archives under wine with the results of the linux64 build.

What is needed, and what happens without it (each a skip that states the missing tool, and a
failure under CI=true, where .ci/run installs them all;
a build or run that fails is a failure):

* the Rust target (``rustup target add x86_64-pc-windows-gnu``) and Debian's
  ``gcc-mingw-w64-x86-64`` (the linker of .cargo/config.toml, and objdump): the fixture
  builds the DLL and the Windows host itself (``cargo build --release -p wafer-fmu --lib
  --example loop_trace --target x86_64-pc-windows-gnu``), a no-op when they are up to date;
* ``wine64`` (Debian 12: wine 8.0) for the closed-loop comparison. wine 8.0 lacks
  bcryptprimitives.dll, which Rust's standard library imports (ProcessPrng); the test then
  builds the one-function shim of win64/bcryptprimitives_shim.c and puts it beside the
  host's .exe only (never into an FMU).

The comparison: the same loop (full scan, 6796 steps of 1 ms, noise seed 3) through the
linux64 .so and the win64 .dll of the same archives. Rust's f64::sin/exp/tanh/powf call the
platform's libm (glibc on Linux, mingw-w64's msvcrt-based one on Windows), whose last bits
may differ; everything else is the same IEEE arithmetic.
"""

import os
import re
import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from conftest import ALGORITHMS, COLUMNS, MODELS, REPO, load_csv, missing, rms

HERE = Path(__file__).resolve().parent
TARGET = "x86_64-pc-windows-gnu"
WIN_RELEASE = REPO / "target" / TARGET / "release"
DLL = WIN_RELEASE / "wafer_fmu.dll"
WIN_HOST = WIN_RELEASE / "examples" / "loop_trace.exe"
LINUX_HOST = REPO / "target" / "release" / "examples" / "loop_trace"
MINGW_GCC = "x86_64-w64-mingw32-gcc"
MINGW_OBJDUMP = "x86_64-w64-mingw32-objdump"
SEED = 3

# DLLs of Windows itself (lower case); API sets (api-ms-win-*) are system DLLs too.
SYSTEM_DLLS = {
    "kernel32.dll", "ntdll.dll", "msvcrt.dll", "userenv.dll", "ws2_32.dll", "advapi32.dll",
    "bcryptprimitives.dll", "bcrypt.dll", "user32.dll", "shell32.dll", "ole32.dll", "oleaut32.dll",
    "secur32.dll", "crypt32.dll", "dbghelp.dll", "psapi.dll", "synchronization.dll",
}
MINGW_RUNTIME = {"libgcc_s_seh-1.dll", "libwinpthread-1.dll", "libstdc++-6.dll"}
FMI_FUNCTIONS = {
    "fmi2GetTypesPlatform", "fmi2GetVersion", "fmi2SetDebugLogging", "fmi2Instantiate", "fmi2FreeInstance",
    "fmi2SetupExperiment", "fmi2EnterInitializationMode", "fmi2ExitInitializationMode", "fmi2Terminate",
    "fmi2Reset", "fmi2GetReal", "fmi2GetInteger", "fmi2GetBoolean", "fmi2GetString", "fmi2SetReal",
    "fmi2SetInteger", "fmi2SetBoolean", "fmi2SetString", "fmi2GetFMUstate", "fmi2SetFMUstate",
    "fmi2FreeFMUstate", "fmi2SerializedFMUstateSize", "fmi2SerializeFMUstate", "fmi2DeSerializeFMUstate",
    "fmi2GetDirectionalDerivative", "fmi2SetRealInputDerivatives", "fmi2GetRealOutputDerivatives",
    "fmi2DoStep", "fmi2CancelStep", "fmi2GetStatus", "fmi2GetRealStatus", "fmi2GetIntegerStatus",
    "fmi2GetBooleanStatus", "fmi2GetStringStatus",
}


def run(cmd, timeout=600, **kw):
    return subprocess.run([str(c) for c in cmd], capture_output=True, text=True, timeout=timeout, **kw)


def windows_target_installed() -> bool:
    p = run(["rustc", "--print", "sysroot"])
    assert p.returncode == 0, p.stderr
    return (Path(p.stdout.strip()) / "lib" / "rustlib" / TARGET / "lib").is_dir()


@pytest.fixture(scope="module")
def windows_build():
    """Builds the win64 DLL and the Windows host; skips when the cross toolchain is missing."""
    if not windows_target_installed():
        missing(f"Rust target {TARGET} not installed (rustup target add {TARGET})")
    for tool in (MINGW_GCC, MINGW_OBJDUMP):
        if shutil.which(tool) is None:
            missing(f"{tool} not found (apt-get install gcc-mingw-w64-x86-64)")
    p = run(["cargo", "build", "--release", "-p", "wafer-fmu", "--lib", "--example", "loop_trace", "--target", TARGET],
            cwd=REPO, timeout=3000)
    assert p.returncode == 0, f"cross build failed:\n{p.stderr[-4000:]}"
    assert DLL.is_file() and WIN_HOST.is_file()
    return DLL


@pytest.fixture(scope="module")
def linux_host():
    p = run(["cargo", "build", "--release", "--example", "loop_trace"], cwd=REPO, timeout=3000)
    assert p.returncode == 0, p.stderr[-4000:]
    return LINUX_HOST


@pytest.fixture(scope="module")
def win_archives(windows_build, wafer_bin, tmp_path_factory):
    out = tmp_path_factory.mktemp("win64_fmus")
    p = run([wafer_bin, "export", "--platforms", "linux64,win64", "--win64-library", windows_build, "--out", out])
    assert p.returncode == 0, p.stdout + p.stderr
    return out


def test_every_archive_carries_the_dll(win_archives, windows_build):
    dll = windows_build.read_bytes()
    for model in MODELS:
        with zipfile.ZipFile(win_archives / f"{model}.fmu") as z:
            names = z.namelist()
            assert f"binaries/linux64/{model}.so" in names
            assert z.read(f"binaries/win64/{model}.dll") == dll, f"{model}: win64 binary differs from {windows_build}"
            assert "documentation/index.html" in names


def test_fmpy_validates_the_two_platform_archives(win_archives):
    from fmpy.validation import validate_fmu

    for model in MODELS:
        assert validate_fmu(str(win_archives / f"{model}.fmu")) == [], model


def objdump(path):
    p = run([MINGW_OBJDUMP, "-p", path])
    assert p.returncode == 0, p.stderr
    return p.stdout


def test_dll_imports_only_system_dlls_and_exports_the_fmi_api(windows_build):
    text = objdump(windows_build)
    imports = {m.lower() for m in re.findall(r"DLL Name: (\S+)", text)}
    assert imports, "no import table found"
    assert not imports & MINGW_RUNTIME, f"mingw runtime DLLs would have to ship with the FMU: {imports & MINGW_RUNTIME}"
    foreign = {d for d in imports if d not in SYSTEM_DLLS and not d.startswith("api-ms-win-")}
    assert not foreign, f"imports outside Windows' system DLLs: {sorted(foreign)}"
    table = text.split("[Ordinal/Name Pointer] Table", 1)
    assert len(table) == 2, "no export table"
    exported = set(re.findall(r"^\s*\[\s*\d+\]\s+(\w+)\s*$", table[1].split("\n\n", 1)[0], re.M))
    # The same FMI functions as the linux64 library: the 34 of FMI 2.0 Co-Simulation, those of
    # FMI 2.0 Model Exchange, and the FMI 3.0 ones (tests/c_api_fmi3.rs checks that list
    # against fmi3Functions.h).
    nm = run(["nm", "-D", "--defined-only", str(REPO / "target" / "release" / "libwafer_fmu.so")])
    assert nm.returncode == 0, nm.stderr
    linux = {line.split()[-1] for line in nm.stdout.splitlines() if line.split()[-1].startswith(("fmi2", "fmi3"))}
    assert FMI_FUNCTIONS <= linux, f"the linux64 library lacks {FMI_FUNCTIONS - linux}"
    assert len({f for f in linux if f.startswith("fmi3")}) == 75, "fmi3Functions.h has 75 functions"
    want = linux
    assert exported == want, f"missing {want - exported}, extra {exported - want}"


def find_wine():
    for name in ("wine64", "wine"):
        if shutil.which(name):
            return shutil.which(name)
    for cand in ("/usr/lib/wine/wine64", "/usr/lib/wine/wine"):
        if os.access(cand, os.X_OK):
            return cand
    return None


@pytest.fixture(scope="module")
def wine_host(windows_build, tmp_path_factory):
    """(wine command, env, folder with the host .exe and, when wine needs it, the shim)."""
    wine = find_wine()
    if wine is None:
        missing("wine not found (apt-get install wine64)")
    d = tmp_path_factory.mktemp("winhost")
    shutil.copy2(WIN_HOST, d / WIN_HOST.name)
    env = dict(os.environ, WINEPREFIX=str(d / "prefix"), WINEDEBUG="err+module", WINEDLLOVERRIDES="mscoree=;mshtml=")
    probe = run([wine, d / WIN_HOST.name], env=env, timeout=300)
    needs_shim = "bcryptprimitives.dll" in probe.stderr and "not found" in probe.stderr
    if needs_shim:
        shim = d / "bcryptprimitives.dll"
        p = run([MINGW_GCC, "-shared", "-O2", "-o", shim, HERE / "win64" / "bcryptprimitives_shim.c",
                 HERE / "win64" / "bcryptprimitives_shim.def", "-ladvapi32"])
        assert p.returncode == 0, p.stderr
        probe = run([wine, d / WIN_HOST.name], env=env, timeout=300)
    assert "usage: loop_trace" in probe.stdout + probe.stderr, f"the Windows host does not start under {wine}:\n{probe.stderr[-3000:]}"
    print(f"\nwine: {wine} ({run([wine, '--version'], env=env).stdout.strip()}); bcryptprimitives shim: {needs_shim}")
    return wine, dict(env, WINEDEBUG="-all"), d


def to_windows_path(p: Path) -> str:
    """wine maps the Unix root to drive Z:."""
    return "Z:" + str(p).replace("/", "\\")




@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_closed_loop_under_wine_equals_linux64(algorithm, win_archives, wine_host, linux_host, tmp_path):
    wine, env, d = wine_host
    args = ["--algorithm", algorithm, "--seed", str(SEED)]
    lin_csv, win_csv = tmp_path / "linux64.csv", tmp_path / "win64.csv"
    p = run([linux_host, win_archives, lin_csv, *args])
    assert p.returncode == 0, p.stdout + p.stderr
    assert "platform=linux64" in p.stdout, p.stdout
    w = run([wine, d / WIN_HOST.name, to_windows_path(win_archives), to_windows_path(win_csv), *args], env=env, timeout=300)
    assert w.returncode == 0, f"under wine ({w.returncode}):\n{w.stdout}\n{w.stderr[-3000:]}"
    assert "platform=win64" in w.stdout, w.stdout
    lin, win = load_csv(lin_csv), load_csv(win_csv)
    assert len(lin["time"]) == len(win["time"]) == 6797
    assert np.array_equal(lin["time"], win["time"])
    devs = {}
    for col in COLUMNS[1:]:
        scale = np.max(np.abs(lin[col]))
        assert scale > 0, col
        devs[col] = (np.max(np.abs(win[col] - lin[col])), scale)
    print(f"\n{algorithm}: max |win64 - linux64| " + ", ".join(f"{c} {d:.3e} (of {s:.3e})" for c, (d, s) in devs.items()))
    # docs/exporting.md: time, reference, reading, error and current bit for bit; the true
    # position (the plant's ripple through each platform's sin and cos) within 2e-15 m.
    for col in ("reference", "measured", "error", "current"):
        assert np.array_equal(win[col], lin[col]), f"{algorithm} {col}: win64 differs from linux64 by {devs[col][0]:.3e}"
    for col in ("position", "true_error"):
        assert devs[col][0] <= 2e-15, f"{algorithm} {col}: win64 deviates by {devs[col][0]:.3e} m"
    assert rms(win["error"]) == rms(lin["error"])


@pytest.fixture(scope="module")
def win_archives3(windows_build, wafer_bin, tmp_path_factory):
    out = tmp_path_factory.mktemp("win64_fmus3")
    p = run([wafer_bin, "export", "--fmi-version", "3", "--platforms", "linux64,win64", "--win64-library", windows_build, "--out", out])
    assert p.returncode == 0, p.stdout + p.stderr
    return out


def test_fmi3_archives_carry_the_dll_and_validate(win_archives3, windows_build):
    from fmpy.validation import validate_fmu

    dll = windows_build.read_bytes()
    for model in ("ScanTrajectory", "WaferStagePlant", "WaferStageController"):
        archive = win_archives3 / f"{model}.fmu"
        with zipfile.ZipFile(archive) as z:
            assert z.read(f"binaries/x86_64-windows/{model}.dll") == dll, model
            assert f"binaries/x86_64-linux/{model}.so" in z.namelist(), model
        assert validate_fmu(str(archive)) == [], model


@pytest.mark.parametrize("algorithm", ["PID", "ANN_FSA"])
def test_fmi3_closed_loop_under_wine_equals_the_fmi2_linux64_loop(algorithm, win_archives, win_archives3, wine_host, linux_host, tmp_path):
    """The win64 FMI 3.0 entry points, driven by the native master's FMI 3.0 host under wine."""
    wine, env, d = wine_host
    args = ["--algorithm", algorithm, "--seed", str(SEED)]
    lin_csv, win_csv = tmp_path / "linux64_fmi2.csv", tmp_path / "win64_fmi3.csv"
    p = run([linux_host, win_archives, lin_csv, *args])
    assert p.returncode == 0, p.stdout + p.stderr
    w = run([wine, d / WIN_HOST.name, to_windows_path(win_archives3), to_windows_path(win_csv), *args], env=env, timeout=300)
    assert w.returncode == 0, f"under wine ({w.returncode}):\n{w.stdout}\n{w.stderr[-3000:]}"
    lin, win = load_csv(lin_csv), load_csv(win_csv)
    assert len(lin["time"]) == len(win["time"]) == 6797
    assert np.array_equal(lin["time"], win["time"])
    for col in COLUMNS[1:]:
        scale = np.max(np.abs(lin[col]))
        dev = np.max(np.abs(win[col] - lin[col]))
        # The true error is the true position's difference (within 2e-15 m, docs/exporting.md)
        # on a signal of micrometres: held to the position's bound, not to its own scale.
        bound = 2e-15 if col == "true_error" else 1e-12 * scale
        assert dev <= bound, f"{algorithm} {col}: win64 FMI 3.0 deviates by {dev:.3e} (scale {scale:.3e})"
