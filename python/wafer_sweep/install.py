"""The worker plugin that installs the testbed archive on every worker of a cluster.

Only the sweep's Dask side imports this module (it needs ``distributed``); the rest of the
package, and ``--serial``, do without.
"""

from __future__ import annotations

from distributed.diagnostics.plugin import WorkerPlugin

from . import loop_study, testbed


class InstallFMU(WorkerPlugin):
    """Extracts the archive on every worker of the cluster, also on workers that join or
    restart later. A worker that holds the extraction of the same SHA-256 keeps it.
    `kind` "loop": the three archives of a loop study (loop_study.prepare), written as they
    are: the native master unpacks them itself, within its limits."""

    def __init__(self, data: bytes, digest: str, kind: str = "testbed"):
        self.data = data
        self.digest = digest
        self.kind = kind
        self.name = f"wafer-sweep-fmu-{digest[:16]}"

    def setup(self, worker=None):
        (loop_study.prepare if self.kind == "loop" else testbed.prepare)(self.data, self.digest)
