"""Execution of a study's runs: in-process (serial) or on a Dask cluster.

Both return one result per run, sorted by run index, whatever the order of completion, so
the CSV does not depend on the scheduling; both pass every result to `sink` as soon as it
arrives (the progressive ``sweep.csv``). Either way the scans run in FMU child processes
(:mod:`wafer_sweep.runner`), one per worker thread, each with one FMU instance reset
between runs, and a per-run time limit.

On Dask the runs go in batches sized from the measured cost of a run (about
``TASK_SECONDS`` of work per task, smaller towards the end so that every worker finishes at
about the same time), two batches in flight per worker thread so that none waits for the
next. A batch whose task was lost (e.g. every worker that ran it died) is resubmitted one
run per task, and a run whose task fails again is recorded as failed with the error, never
dropped. (A worker that dies has its tasks rescheduled by the scheduler in the first place.)
"""

from __future__ import annotations

import hashlib
import math
import os
import sys
import tempfile
import time
import zipfile
from collections import deque
from contextlib import contextmanager, nullcontext
from pathlib import Path

from . import worker

TASK_SECONDS = 1.0  # target work per Dask task
PROBE_BATCH = 2  # runs per task before the cost of a run is known
MAX_BATCH = 2000
IN_FLIGHT = 2  # tasks per worker thread
# Up to this many runs the figures are drawn on the cluster's workers (draw_figures); for
# more, sending the table to them would cost more than it saves.
FIGURES_ON_WORKERS_MAX_RUNS = 100_000


class Stats:
    """What a sweep spent its time on (filled by run_serial / run_dask)."""

    def __init__(self):
        self.runs = 0
        self.workers = 0  # worker threads (1 for serial)
        self.tasks = 0
        self.batch_sizes: list[int] = []
        self.fmu_s = 0.0  # in the FMU's doStep, summed over the workers
        self.fmu_cpu_s = 0.0  # CPU time of the FMU children in those doSteps (< fmu_s: a loaded machine)
        self.task_s = 0.0  # inside the tasks, summed
        self.start_s = 0.0  # starting FMU children, summed
        self.starts = 0  # FMU children started
        self.wall_s = 0.0  # of the whole execution
        self.package_sent = None  # whether this package was sent to the workers (None: not asked to)
        self.archive = ""  # the archive's SHA-256 (Dask)
        self.cluster_workers = 0  # workers when the sweep started (Dask)
        self.reused_on = 0  # of which already held the archive's extraction
        self.children_kept = 0  # FMU children of the archive already running on them
        self.phases: dict[str, float] = {}  # the fixed costs around the execution, seconds by name
        self.figures_on_workers: list[str] = []  # the figures drawn on the cluster's workers (Dask)

    @contextmanager
    def phase(self, name: str):
        """Times the block as the fixed cost `name` (summed when it recurs)."""
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.phases[name] = self.phases.get(name, 0.0) + time.perf_counter() - t0

    @property
    def overhead(self) -> float:
        """The fraction of the workers' time not spent in the FMU: 1 - fmu / (workers x wall)."""
        if self.wall_s <= 0 or self.workers <= 0:
            return math.nan
        return 1.0 - self.fmu_s / (self.workers * self.wall_s)

    def as_dict(self) -> dict:
        d = dict(vars(self))
        d["overhead"] = self.overhead
        d.pop("batch_sizes")
        d.update({f"{k}_s": v for k, v in d.pop("phases").items()})
        d["batch_min"] = min(self.batch_sizes, default=0)
        d["batch_max"] = max(self.batch_sizes, default=0)
        return d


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


def _limit(study, run_timeout):
    limit = getattr(study, "run_timeout", None) if run_timeout is None else run_timeout
    return None if not limit else float(limit)


def serial_runner(study, run_timeout: float | None = None):
    """The FMU child of run_serial (a Runner), for several calls of run_serial."""
    from .runner import Runner

    data = study.archive_bytes()
    digest = digest_of(data)
    if study.bed() is None:
        folder, _, _ = worker.prepare(str(study.fmu), digest)
    else:
        from .loop_study import prepare

        folder = prepare(data, digest)
    return Runner(folder, digest, _limit(study, run_timeout), study.bed())


def run_serial(study, runs=None, progress: bool = True, run_timeout: float | None = None, sink=None,
               stats: Stats | None = None, runner=None) -> list[dict]:
    """Every run in this process's FMU child, one after the other (the same code as on
    Dask). `run_timeout` (s) overrides the study's time limit per run; `sink(results)` gets
    the results as they come; `stats` (a Stats) is filled. `runner` (from serial_runner)
    is used and left running; by default a new one is started and closed."""
    runs = study.runs() if runs is None else runs
    t0 = time.perf_counter()
    own = runner is None
    if own:
        with (nullcontext() if stats is None else stats.phase("FMU install")):
            runner = serial_runner(study, run_timeout)
    start_before, starts_before = runner.start_s, runner.starts
    bar = Progress(len(runs), progress)
    out, fmu_s, cpu_s = [], 0.0, 0.0
    try:
        for res, dt, dc in runner.run_many(runs):
            fmu_s += dt
            cpu_s += dc
            out.append(res)
            if sink is not None:
                sink([res])
            bar.update([res])
    finally:
        if own:
            runner.close()
    bar.finish()
    if stats is not None:
        wall = time.perf_counter() - t0
        stats.runs, stats.workers, stats.tasks, stats.batch_sizes = len(runs), 1, 1, [len(runs)]
        stats.fmu_s, stats.fmu_cpu_s, stats.task_s, stats.wall_s = fmu_s, cpu_s, wall, wall
        stats.start_s, stats.starts = runner.start_s - start_before, runner.starts - starts_before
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


def package_digest() -> str:
    """The SHA-256 of this package's sources (names and contents), as package_zip packs them."""
    h = hashlib.sha256()
    for p in sorted(Path(__file__).resolve().parent.glob("*.py")):
        h.update(p.name.encode() + b"\0" + p.read_bytes() + b"\0")
    return h.hexdigest()


PACKAGE_KEY = ["wafer_sweep", "package"]  # the scheduler's metadata: the digest uploaded last


def upload_package(client) -> bool:
    """Sends this package to the cluster's workers (``Client.upload_file``: also to workers
    that join later), unless the scheduler records that this very version (package_digest)
    was uploaded before. Returns whether it was sent."""
    digest = package_digest()
    if client.get_metadata(PACKAGE_KEY, None) == digest:
        return False
    with tempfile.TemporaryDirectory() as tmp:
        client.upload_file(str(package_zip(tmp)))
    client.set_metadata(PACKAGE_KEY, digest)
    return True


def draw_figures(client, study, table: list[dict]) -> dict[str, bytes | None]:
    """The sweep's figures (report.FIGURES) drawn on the cluster's workers, each on its own
    worker at the same time, while the client waits: {kind: PNG bytes, or None for no
    heatmap}. A figure whose task fails (e.g. a worker without matplotlib, or one that
    left) is missing from the answer, and report.write_all draws it in this process; so
    are both for a table of more than FIGURES_ON_WORKERS_MAX_RUNS runs."""
    from .report import FIGURES, figure_png

    if len(table) > FIGURES_ON_WORKERS_MAX_RUNS:
        return {}
    where = sorted(client.scheduler_info().get("workers", {}))
    futures = {}
    for i, kind in enumerate(FIGURES):
        placed = {"workers": [where[i % len(where)]], "allow_other_workers": True} if where else {}
        futures[kind] = client.submit(figure_png, kind, study, table, pure=False, **placed)
    drawn = {}
    for kind, f in futures.items():
        try:
            drawn[kind] = f.result()
        except Exception:  # noqa: BLE001 - drawn by the client instead
            pass
        finally:
            f.release()
    return drawn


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


def _threads(client) -> int:
    info = client.scheduler_info().get("workers", {})
    return max(1, sum(int(w.get("nthreads", 1) or 1) for w in info.values()))


def run_dask(study, client=None, scheduler: str | None = None, workers: int | None = None,
             runs=None, chunk: int | None = None, progress: bool = True, upload: bool | None = None,
             run_timeout: float | None = None, sink=None, stats: Stats | None = None, after=None) -> list[dict]:
    """Every run on Dask: on `client` if given, else on the cluster at `scheduler`, else on
    a new LocalCluster with `workers` processes (default: one per core), closed afterwards.

    `upload` sends this package to the workers (default: when connecting to `scheduler`).
    `chunk` fixes the runs per task (default: sized from the measured cost of a run);
    `run_timeout`, `sink` and `stats` as for run_serial. `after(client, results)` is called
    once every run is in, while the client is still connected (e.g. draw_figures).
    """
    from dask.distributed import Client, as_completed

    runs = study.runs() if runs is None else runs
    limit = _limit(study, run_timeout)
    stats = Stats() if stats is None else stats
    own_cluster = own_client = plugin = None
    if client is None:
        with stats.phase("connection"):
            if scheduler:
                client = own_client = Client(scheduler)
                upload = True if upload is None else upload
            else:
                own_cluster = local_cluster(workers)
                client = own_client = Client(own_cluster)
                client.wait_for_workers(len(own_cluster.workers))
    pending = {}  # future -> its runs
    t_start = time.perf_counter()
    try:
        if upload:
            with stats.phase("package upload"):
                stats.package_sent = upload_package(client)
        with stats.phase("FMU install"):
            from .install import InstallFMU

            data = study.archive_bytes()
            digest = digest_of(data)
            try:
                held = client.run(worker.installed, digest)
            except Exception:  # noqa: BLE001 - e.g. a worker with another version of this package
                held = {}
            stats.archive = digest
            stats.reused_on = sum(h["archive"] for h in held.values())
            stats.children_kept = sum(len(h["children"]) for h in held.values())
            stats.cluster_workers = len(held)
            # A worker plugin, not scattered data: a worker that dies (e.g. in the FMU) would
            # take scattered data with it, and every task depending on it. A worker that has
            # extracted this archive (the same SHA-256) before keeps its extraction.
            plugin = InstallFMU(data, digest, study.kind)
            client.register_plugin(plugin)
        threads = _threads(client)
        bed = study.bed()
        bar = Progress(len(runs), progress)
        queue = deque(runs)
        results = {}
        cost = [0.0, 0]  # task seconds (child start-up excluded), runs
        sizes = []
        totals = {"fmu_s": 0.0, "fmu_cpu_s": 0.0, "wall_s": 0.0, "start_s": 0.0, "starts": 0}
        ac = as_completed()

        def batch_size() -> int:
            if chunk is not None:
                return chunk
            if cost[1] == 0:
                return PROBE_BATCH
            per_run = max(cost[0] / cost[1], 1e-6)
            size = max(1, round(TASK_SECONDS / per_run))
            # Towards the end, smaller batches: every worker thread gets a share of what is left.
            tail = math.ceil(len(queue) / (IN_FLIGHT * threads))
            return max(1, min(size, tail, MAX_BATCH))

        def submit(part):
            f = client.submit(worker.run_batch, digest, part, limit, bed=bed, pure=False)
            pending[f] = part
            ac.add(f)
            sizes.append(len(part))

        def top_up():
            while queue and len(pending) < IN_FLIGHT * threads:
                n = batch_size()
                submit([queue.popleft() for _ in range(min(n, len(queue)))])

        top_up()
        for f in ac:
            part = pending.pop(f)
            try:
                out = f.result()
                res = out["results"]
                for k in totals:
                    totals[k] += out[k]
                cost[0] += out["wall_s"] - out["start_s"]
                cost[1] += len(res)
            except Exception as e:  # noqa: BLE001 - a lost task: retry its runs one by one
                if len(part) > 1:
                    for r in part:
                        submit([r])
                    continue
                res = [worker.failed(part[0], f"task failed: {type(e).__name__}: {e}")]
            finally:
                f.release()
            for r in res:
                results[r["index"]] = r
            if sink is not None:
                sink(res)
            bar.update(res)
            threads = _threads(client)  # workers may have left or joined
            top_up()
        bar.finish()
        missing = [r for r in runs if r.index not in results]
        for r in missing:  # cannot happen; kept so that no run is ever silently dropped
            results[r.index] = worker.failed(r, "no result came back from the cluster")
            if sink is not None:
                sink([results[r.index]])
        stats.runs, stats.workers, stats.tasks, stats.batch_sizes = len(runs), threads, len(sizes), sizes
        stats.fmu_s, stats.fmu_cpu_s = totals["fmu_s"], totals["fmu_cpu_s"]
        stats.task_s, stats.start_s, stats.starts = totals["wall_s"], totals["start_s"], totals["starts"]
        stats.wall_s = time.perf_counter() - t_start
        ordered = [results[k] for k in sorted(results)]
        if after is not None:
            after(client, ordered)
        return ordered
    finally:
        t_end = time.perf_counter()
        if pending:  # interrupted: the cluster stops what it has not started
            try:
                client.cancel(list(pending))
            except Exception:  # noqa: BLE001
                pass
        if own_client is None and plugin is not None:
            try:  # a shared cluster: leave no plugin behind (the workers keep their extraction)
                client.unregister_worker_plugin(plugin.name)
            except Exception:  # noqa: BLE001
                pass
        if own_client is not None:
            own_client.close()
        if own_cluster is not None:
            own_cluster.close()
        stats.phases["disconnection"] = time.perf_counter() - t_end
