"""The ``wafer-fmu`` command of the installed package.

``wafer-fmu export`` and ``wafer-fmu simulate`` run in this process on the extension (the
exporter and the native master of the Rust command, same options, same files and output);
every other subcommand (``run``, ``tune``) and option runs the Rust command itself, found
as ``$WAFER_FMU_BIN`` or ``wafer-fmu`` elsewhere on ``PATH`` (``cargo build --release`` in
the repository: ``target/release/wafer-fmu``).
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
from pathlib import Path


def _rust_command(argv: list[str]) -> int:
    me = Path(sys.argv[0]).resolve() if sys.argv and sys.argv[0] else None
    cands = [os.environ.get("WAFER_FMU_BIN")]
    for d in os.environ.get("PATH", "").split(os.pathsep):
        cands.append(os.path.join(d, "wafer-fmu"))
    for c in cands:
        if c and os.path.isfile(c) and os.access(c, os.X_OK) and Path(c).resolve() != me:
            with open(c, "rb") as f:
                if f.read(4) != b"\x7fELF":  # a console script, e.g. this one
                    continue
            os.execv(c, [c, *argv])
    print(f"error: wafer-fmu {' '.join(argv[:1])}: this subcommand or option needs the Rust command; "
          "set WAFER_FMU_BIN or put wafer-fmu on PATH (cargo build --release in the repository)", file=sys.stderr)
    return 2


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="wafer-fmu", description="The wafer-stage FMUs: export and simulate "
                                "(in this process); run and tune through the Rust command.")
    sub = p.add_subparsers(dest="command", required=True)
    e = sub.add_parser("export", help="write one archive per model (and the SSP package)")
    e.add_argument("--config", type=Path, help="start-value overrides per model ([trajectory], [plant], [controller])")
    e.add_argument("--out", type=Path, default=Path("dist"), help="output folder (default: dist)")
    e.add_argument("--fmi-version", default="2", help="2, 3, or 2,3 (both, into fmi2/ and fmi3/ of --out)")
    e.add_argument("--ssp", action="store_true", help="also write WaferStageLoop.ssp (FMI 2.0 archives)")
    s = sub.add_parser("simulate", help="run one closed loop through exported archives")
    s.add_argument("--fmus", type=Path, default=Path("dist"), help="folder with the three archives (default: dist)")
    s.add_argument("--set", action="append", default=[], metavar="MODEL.NAME=VALUE")
    s.add_argument("--step", type=float, default=1e-3, help="communication step [s]")
    s.add_argument("--stop", type=float, help="stop time [s] (default: the trajectory's duration)")
    s.add_argument("--csv", type=Path, help="output CSV (time, reference, measured, position, error, current)")
    s.add_argument("--plant", type=Path, help="your own plant: an FMI 2.0 Co-Simulation FMU")
    s.add_argument("--map", action="append", default=[], metavar="ROLE=NAME[*FACTOR]")
    s.add_argument("--plant-set", action="append", default=[], metavar="NAME=VALUE")
    s.add_argument("--progress", action="store_true", help="a progress line on stderr")
    return p


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    p = _parser()
    if not argv or argv[0] not in ("export", "simulate", "-h", "--help"):
        return _rust_command(argv)
    args, rest = p.parse_known_args(argv)
    if rest:
        return _rust_command(argv)
    from . import _native
    from .loop import _ProgressLine
    try:
        if args.command == "export":
            versions = sorted({int(v) for v in args.fmi_version.split(",") if v.strip()})
            if not versions or any(v not in (2, 3) for v in versions):
                raise ValueError(f"--fmi-version {args.fmi_version}: expected 2, 3 or 2,3")
            config = args.config.read_text() if args.config else None
            for v in versions:
                out = args.out / f"fmi{v}" if len(versions) > 1 else args.out
                paths, notices = _native.export(str(out), v, config, args.ssp and v == 2)
                for n in notices:
                    print(f"warning: {n}", file=sys.stderr)
                for path in paths:
                    print(f"wrote {path}")
        else:
            r = _native.simulate(str(args.fmus), plant=None if args.plant is None else str(args.plant),
                                 map=args.map, set=args.set, plant_set=args.plant_set, step=args.step,
                                 stop=args.stop, progress=_ProgressLine(args.step) if args.progress else None,
                                 csv=None if args.csv is None else str(args.csv))
            print(r["summary"])
    except (ValueError, _native.WaferFmuError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
