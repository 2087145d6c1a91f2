"""Execution of a study's runs: in-process (serial) or on a Dask cluster.

Both return one result per run, sorted by run index, whatever the order of completion, so
the CSV does not depend on the scheduling. On Dask, the runs go in chunks (a few runs per
task, keeping the scheduler overhead small against ~20 ms per run); a chunk whose task was
lost (a worker crashed, e.g. in the FMU) is resubmitted one run per task, and a run whose
task fails again is recorded as failed with the error, never dropped.
"""

from __future__ import annotations

import hashlib
import math
import os
import sys
import tempfile
import time
import zipfile
from pathlib import Path

from . import worker


class Progress:
    """A progress line on stderr: done/total, statuses, rate, ETA. Redrawn in place on a
    terminal; otherwise one line per 10 %."""

    def __init__(self, total: int, enabled: bool = True, stream=None, label: str = "runs"):
        self.total, self.enabled, self.label = total, enabled, label
        self.stream = stream or sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.done = 0
        self.counts = {"ok": 0, "diverged": 0, "failed": 0}
        self.t0 = time.perf_counter()
        self.next_mark = 0.1

    def update(self, results) -> None:
        for r in results:
            self.done += 1
            self.counts[r["status"]] = self.counts.get(r["status"], 0) + 1
        if not self.enabled:
            return
        frac = self.done / self.total if self.total else 1.0
        if self.tty:
            self.stream.write("\r" + self.line())
            self.stream.flush()
        elif frac >= self.next_mark or self.done == self.total:
            self.stream.write(self.line() + "\n")
            self.stream.flush()
            while self.next_mark <= frac:
                self.next_mark += 0.1

    def line(self) -> str:
        dt = time.perf_counter() - self.t0
        rate = self.done / dt if dt > 0 else 0.0
        eta = (self.total - self.done) / rate if rate > 0 else math.inf
        pct = 100.0 * self.done / self.total if self.total else 100.0
        c = self.counts
        eta_s = f"eta {eta:5.0f} s" if math.isfinite(eta) else "eta     ? s"
        return (f"[{self.done:>{len(str(self.total))}}/{self.total} {self.label} {pct:5.1f} %] "
                f"ok {c['ok']}  diverged {c['diverged']}  failed {c['failed']}  "
                f"{rate:6.1f} runs/s  {eta_s}")

    def finish(self) -> float:
        dt = time.perf_counter() - self.t0
        if self.enabled and self.tty:
            self.stream.write("\n")
            self.stream.flush()
        return dt


def digest_of(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def run_serial(study, runs=None, progress: bool = True) -> list[dict]:
    """Every run in this process, one after the other (the same task code as on Dask)."""
    runs = study.runs() if runs is None else runs
    data = Path(study.fmu).read_bytes()
    unzipdir, md, step = worker.prepare(str(study.fmu), digest_of(data))
    bar = Progress(len(runs), progress)
    out = []
    for r in runs:
        res = worker.run_one(r, unzipdir, md, step)
        out.append(res)
        bar.update([res])
    bar.finish()
    return sorted(out, key=lambda r: r["index"])


def package_zip(directory: str | Path) -> Path:
    """A zip of this package, for ``Client.upload_file`` (workers of an existing cluster
    then need only fmpy, numpy and distributed)."""
    pkg = Path(__file__).resolve().parent
    path = Path(directory) / "wafer_sweep.zip"
    with zipfile.ZipFile(path, "w") as z:
        for p in sorted(pkg.glob("*.py")):
            z.write(p, f"wafer_sweep/{p.name}")
    return path


def local_cluster(workers: int | None = None):
    """The default cluster: one single-threaded worker process per core, on loopback."""
    from dask.distributed import LocalCluster

    return LocalCluster(
        n_workers=workers or os.cpu_count() or 1,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
    )


def run_dask(study, client=None, scheduler: str | None = None, workers: int | None = None,
             runs=None, chunk: int | None = None, progress: bool = True, upload: bool | None = None) -> list[dict]:
    """Every run on Dask: on `client` if given, else on the cluster at `scheduler`, else on
    a new LocalCluster with `workers` processes (default: one per core), closed afterwards.

    `upload` sends this package to the workers (default: when connecting to `scheduler`).
    """
    from dask.distributed import Client, as_completed

    runs = study.runs() if runs is None else runs
    own_cluster = own_client = plugin = None
    if client is None:
        if scheduler:
            client = own_client = Client(scheduler)
            upload = True if upload is None else upload
        else:
            own_cluster = local_cluster(workers)
            client = own_client = Client(own_cluster)
            client.wait_for_workers(len(own_cluster.workers))
    try:
        if upload:
            with tempfile.TemporaryDirectory() as tmp:
                client.upload_file(str(package_zip(tmp)))
        n_workers = max(1, len(client.scheduler_info().get("workers", {})))
        if chunk is None:
            chunk = max(1, min(16, math.ceil(len(runs) / (n_workers * 8))))
        data = Path(study.fmu).read_bytes()
        digest = digest_of(data)
        # A worker plugin, not scattered data: a worker that dies (e.g. in the FMU) would
        # take scattered data with it, and every task depending on it.
        plugin = worker.InstallFMU(data, digest)
        client.register_plugin(plugin)
        fmu = None
        bar = Progress(len(runs), progress)
        pending = {}  # future -> its runs
        for i in range(0, len(runs), chunk):
            part = runs[i:i + chunk]
            pending[client.submit(worker.run_chunk, fmu, digest, part, pure=False)] = part
        results = {}
        ac = as_completed(list(pending))
        for f in ac:
            part = pending.pop(f)
            try:
                res = f.result()
            except Exception as e:  # noqa: BLE001 - a lost task: retry its runs one by one
                if len(part) > 1:
                    for r in part:
                        g = client.submit(worker.run_chunk, fmu, digest, [r], pure=False)
                        pending[g] = [r]
                        ac.add(g)
                    continue
                res = [worker.failed(part[0], f"task failed: {type(e).__name__}: {e}")]
            finally:
                f.release()
            for r in res:
                results[r["index"]] = r
            bar.update(res)
        bar.finish()
        missing = [r for r in runs if r.index not in results]
        for r in missing:  # cannot happen; kept so that no run is ever silently dropped
            results[r.index] = worker.failed(r, "no result came back from the cluster")
        return [results[k] for k in sorted(results)]
    finally:
        if own_client is None and plugin is not None:
            try:  # a shared cluster: leave no plugin behind (the workers keep their extraction)
                client.unregister_worker_plugin(plugin.name)
            except Exception:  # noqa: BLE001
                pass
        if own_client is not None:
            own_client.close()
        if own_cluster is not None:
            own_cluster.close()

