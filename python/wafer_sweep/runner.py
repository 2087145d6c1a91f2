"""The FMU in a child process: scans with a time limit per run.

An FMU call cannot be interrupted from Python (not in a thread, not by a signal handler,
which runs only between bytecodes), so every process that runs scans (a Dask worker, or
the sweep itself with ``--serial``) keeps one child process, ``python -m
wafer_sweep.runner``, that holds the :class:`~wafer_sweep.testbed.Testbed` instance and runs
one scan per request. The parent waits for each result with the run's time limit; a run
that exceeds it (or a child that dies in the FMU) is recorded as failed with its
parameters, the child is killed and a new one started for the next run.

Protocol, over two pipes (the child's stdout is redirected to its stderr, so that
nothing the FMU prints can corrupt it): length-prefixed pickles, ``("init", unzipdir,
digest, bed)`` -> ``("ready", pid)`` (``bed`` None: the testbed of the extraction at
``unzipdir``; a loop study's: :class:`wafer_sweep.loop_study.LoopBed` on the archives in
that folder), then ``("run", index, start_values, stop_time)`` ->
``("result", result, fmu_seconds, fmu_cpu_seconds)``, one result per request, in order; the
parent keeps the next request in the pipe while the child runs one (:meth:`Runner.run_many`).
The child exits when its request pipe closes (the parent exited, however it ended).
"""

from __future__ import annotations

import os
import pickle
import select
import struct
import subprocess
import sys
import time
from pathlib import Path

from .testbed import empty_result

START_TIMEOUT = 120.0  # s: interpreter, fmpy and the model description
WINDOW = 2  # requests in the child's pipe: the one it runs and the next
_HEADER = struct.Struct("<Q")


class ChildDied(Exception):
    pass


def _exit_words(code) -> str:
    """``killed by SIGSEGV (exit status -11)``, ``exit status 3``."""
    if code is not None and code < 0:
        import signal

        try:
            return f"killed by {signal.Signals(-code).name} (exit status {code})"
        except ValueError:
            pass
    return f"exit status {code}"


def _send(fd: int, obj) -> None:
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    view = memoryview(_HEADER.pack(len(data)) + data)
    while view:
        n = os.write(fd, view)
        view = view[n:]


def _read_exact(fd: int, n: int, deadline: float | None) -> bytes | None:
    """n bytes from fd; None at the deadline; ChildDied at end of file."""
    chunks, got = [], 0
    while got < n:
        if deadline is not None:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            ready, _, _ = select.select([fd], [], [], left)
            if not ready:
                return None
        data = os.read(fd, n - got)
        if not data:
            raise ChildDied()
        chunks.append(data)
        got += len(data)
    return b"".join(chunks)


def _recv(fd: int, deadline: float | None = None):
    head = _read_exact(fd, _HEADER.size, deadline)
    if head is None:
        return None
    (n,) = _HEADER.unpack(head)
    body = _read_exact(fd, n, None)  # the rest of a message follows at once
    return pickle.loads(body)


def _pythonpath() -> str:
    """The directory (or zip, on a cluster that received the package) holding this package."""
    here = str(Path(__file__).resolve().parent.parent) if Path(__file__).exists() else str(Path(__file__).parent.parent)
    rest = os.environ.get("PYTHONPATH")
    return here if not rest else here + os.pathsep + rest


class Runner:
    """One child process running scans of the archive extracted at `unzipdir`.

    ``run(run)`` -> (result, seconds in the FMU's doStep, CPU seconds in it). `limit` (s, None: no limit) is
    the time limit of a run.
    """

    def __init__(self, unzipdir: str, digest: str, limit: float | None = None, bed: dict | None = None):
        from .worker import _key

        self.unzipdir, self.digest, self.limit, self.bed = str(unzipdir), digest, limit, bed
        self.key = _key(digest, bed)
        self.proc = None
        self.req = self.res = None
        self.starts = 0
        self.start_s = 0.0  # time spent starting children, summed

    # -- the child -------------------------------------------------------------------------

    def start(self) -> None:
        t0 = time.perf_counter()
        req_r, req_w = os.pipe()
        res_r, res_w = os.pipe()
        env = dict(os.environ, PYTHONPATH=_pythonpath())
        try:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "wafer_sweep.runner", str(req_r), str(res_w)],
                pass_fds=(req_r, res_w), env=env, stdin=subprocess.DEVNULL, start_new_session=True,
            )
        finally:
            os.close(req_r)
            os.close(res_w)
        self.req, self.res = req_w, res_r
        self.starts += 1
        try:
            _send(self.req, ("init", self.unzipdir, self.digest, self.bed))
            msg = _recv(self.res, time.monotonic() + START_TIMEOUT)
        except (ChildDied, OSError) as e:
            code = self.kill()
            raise RuntimeError(f"the FMU process did not start (exit status {code}): {e}") from e
        if msg is None or msg[0] != "ready":
            self.kill()
            raise RuntimeError(f"the FMU process did not start within {START_TIMEOUT:g} s: {msg!r}")
        self.start_s += time.perf_counter() - t0

    def kill(self):
        """Ends the child (if any); returns its exit status."""
        code = None
        for fd in (self.req, self.res):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self.req = self.res = None
        if self.proc is not None:
            if self.proc.poll() is None:
                self.proc.kill()
            try:
                code = self.proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                code = None
            self.proc = None
        return code

    def close(self) -> None:
        """Asks the child to exit (closing its request pipe), then makes sure it did."""
        if self.proc is None:
            return
        os.close(self.req)
        self.req = None
        try:
            self.proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            pass
        self.kill()

    # -- runs ------------------------------------------------------------------------------

    @property
    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def run(self, run) -> tuple[dict, float, float]:
        """One run: (result, seconds in the FMU's doStep, CPU seconds in it)."""
        return next(self.run_many([run]))

    def run_many(self, runs):
        """Yields (result, seconds in doStep, CPU seconds in it) for each run, in order.

        The next request is in the child's pipe before the current result is read
        (``WINDOW`` requests outstanding), so the child never waits for the parent between
        runs; the time limit of a run counts from the moment its result is awaited. A run
        whose child died or exceeded the limit is failed, the child is killed, and the
        requests it had not answered go to a new child."""
        runs = list(runs)
        done = sent = 0
        try:
            while done < len(runs):
                if self.proc is not None and self.proc.poll() is not None:  # died between runs
                    self.kill()
                if self.proc is None:
                    self.start()
                    sent = done
                run = runs[done]
                try:
                    while sent < min(len(runs), done + WINDOW):
                        r = runs[sent]
                        _send(self.req, ("run", r.index, dict(r.start_values), r.stop_time))
                        sent += 1
                    msg = _recv(self.res, None if self.limit is None else time.monotonic() + self.limit)
                except (ChildDied, OSError):
                    code = self.kill()
                    out = empty_result(run.index)
                    out["message"] = f"the FMU process died during the run ({_exit_words(code)})"
                    done += 1
                    yield out, 0.0, 0.0
                    continue
                if msg is None:
                    self.kill()
                    out = empty_result(run.index)
                    out["message"] = f"exceeded the time limit of {self.limit:g} s per run (run_timeout); stopped"
                    done += 1
                    yield out, self.limit, self.limit
                    continue
                _, result, fmu_s, cpu_s = msg
                assert result["index"] == run.index, (result["index"], run.index)
                done += 1
                yield result, fmu_s, cpu_s
        finally:
            if sent > done and self.proc is not None:  # left early: the child's answers would come late
                self.kill()


def _child(req: int, res: int) -> int:
    from .testbed import Testbed, prepare

    os.dup2(2, 1)  # whatever the FMU or fmpy print goes to stderr, not into the results pipe
    sys.stdout = sys.stderr
    try:
        msg = _recv(req)
    except ChildDied:
        return 0
    _, unzipdir, digest, kind = msg
    if kind is None:
        unzipdir, md, step = prepare(unzipdir, digest)
        bed = Testbed(unzipdir, md, step)
    else:
        from .loop_study import LoopBed

        bed = LoopBed(unzipdir, kind)
    _send(res, ("ready", os.getpid()))
    while True:
        try:
            msg = _recv(req)
        except ChildDied:  # the parent closed the pipe or exited
            return 0
        _, index, start_values, stop_time = msg
        before, cpu_before = bed.fmu_s, bed.fmu_cpu_s
        result = bed.run(index, start_values, stop_time)
        try:
            _send(res, ("result", result, bed.fmu_s - before, bed.fmu_cpu_s - cpu_before))
        except OSError:  # the parent is gone
            return 0


if __name__ == "__main__":
    try:
        sys.exit(_child(int(sys.argv[1]), int(sys.argv[2])))
    except KeyboardInterrupt:
        sys.exit(130)
