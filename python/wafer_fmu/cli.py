"""The ``wafer-fmu`` command of the installed package.

Every subcommand and option of the Rust command (``run``, ``export``, ``simulate``,
``tune``, ``analyze``; ``wafer-fmu --help``) runs in this process on the extension: the
same command-line parser and code as the Rust binary, with the FMU library inside the
extension as the default ``--library``; same files, same output, same exit status (0 ok,
1 failed, 2 usage). Ctrl-C stops it as it stops the Rust command.
"""

from __future__ import annotations

import signal
import sys


def main(argv: list[str] | None = None) -> int:
    """Runs ``wafer-fmu ARGV...`` and returns its exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    from . import _native
    sys.stdout.flush()
    sys.stderr.flush()
    # The command runs in native code with the GIL released: Python's own SIGINT handler
    # would only run after it returns, so Ctrl-C ends the process, as with the Rust binary.
    previous = signal.signal(signal.SIGINT, signal.SIG_DFL) if _is_main_thread() else None
    try:
        return int(_native.cli(argv))
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)


def _is_main_thread() -> bool:
    import threading
    return threading.current_thread() is threading.main_thread()


if __name__ == "__main__":
    sys.exit(main())
