"""The worker plugin that installs the testbed archive on every worker of a cluster.

Only the sweep's Dask side imports this module (it needs ``distributed``); the rest of the
package, and ``--serial``, do without.
"""

from __future__ import annotations

from distributed.diagnostics.plugin import WorkerPlugin

from .testbed import prepare


class InstallFMU(WorkerPlugin):
    """Extracts the archive on every worker of the cluster, also on workers that join or
    restart later. A worker that holds the extraction of the same SHA-256 keeps it."""

    def __init__(self, data: bytes, digest: str):
        self.data = data
        self.digest = digest
        self.name = f"wafer-sweep-fmu-{digest[:16]}"

    def setup(self, worker=None):
        prepare(self.data, self.digest)
