"""The platform's FMU archives of the installed package.

The FMU library's binary is inside the extension ``wafer_fmu._native``; :func:`archive`
exports the archives from it once per FMI version into a cache folder (the same exporter
as ``wafer-fmu export``) and returns their paths, from any working directory.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
from pathlib import Path

#: The archives of one export: the three loop FMUs and the testbed that composes them.
MODELS = ("ScanTrajectory", "WaferStageController", "WaferStagePlant", "WaferStageTestbed")


def _native():
    try:
        from . import _native
    except ImportError as e:  # the source tree without the built extension
        raise ImportError(
            "wafer_fmu._native is missing: install the package (pip install . from the repository, "
            "or bash tests/run.sh) instead of using the source folder") from e
    return _native


def cache_dir() -> Path:
    """The folder of the exported archives: ``$WAFER_FMU_CACHE``, else
    ``$XDG_CACHE_HOME/wafer-fmu`` (``~/.cache/wafer-fmu``), one sub-folder per build of the
    extension."""
    native = _native()
    root = os.environ.get("WAFER_FMU_CACHE")
    if not root:
        root = os.path.join(os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "wafer-fmu")
    st = os.stat(native.__file__)
    key = hashlib.sha256(f"{native.GENERATION_TOOL}|{native.__file__}|{st.st_size}|{st.st_mtime_ns}".encode())
    return Path(root) / f"{native.__version__}-{key.hexdigest()[:12]}"


def archives(fmi_version: int = 2) -> dict[str, Path]:
    """Model identifier -> path of its archive (FMI ``fmi_version``: 2 or 3), exported on
    first use with the default start values."""
    if fmi_version not in (2, 3):
        raise ValueError(f"fmi_version = {fmi_version!r}; expected 2 or 3")
    folder = cache_dir() / f"fmi{fmi_version}"
    if not all((folder / f"{m}.fmu").is_file() for m in MODELS):
        folder.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".fmi{fmi_version}-", dir=folder.parent))
        try:
            _native().export(str(tmp), fmi_version)
            try:
                os.replace(tmp, folder)  # atomic; another process may have won the race
            except OSError:
                if not all((folder / f"{m}.fmu").is_file() for m in MODELS):
                    raise
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
    return {m: folder / f"{m}.fmu" for m in MODELS}


def archive(name: str = "WaferStageController", fmi_version: int = 2) -> Path:
    """The path of one archive: ``archive("WaferStageController")``,
    ``archive("WaferStagePlant", fmi_version=3)``; ``name`` is a model identifier of
    :data:`MODELS` (with or without ``.fmu``)."""
    name = name.removesuffix(".fmu")
    if name not in MODELS:
        raise ValueError(f"archive {name!r}: expected one of {', '.join(MODELS)}")
    return archives(fmi_version)[name]


def export(out: str | os.PathLike, fmi_version: int = 2, config: str | None = None,
           ssp: bool = False) -> list[Path]:
    """Writes the archives into ``out`` as ``wafer-fmu export --fmi-version N [--config
    FILE] [--ssp]`` does; ``config`` is the text of a configuration file (start values per
    model: ``[controller] algorithm = "PID"``). Returns the paths written; the exporter's
    notices are printed."""
    paths, notices = _native().export(str(out), int(fmi_version), config, bool(ssp))
    for n in notices:
        print(f"note: {n}")
    return [Path(p) for p in paths]
