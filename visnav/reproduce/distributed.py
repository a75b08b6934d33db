"""Runs the independent stages of a job as Ray tasks (``visnav reproduce --ray [ADDR]``).

:class:`RayPool` is the pool :func:`visnav.reproduce.pipeline.run_stages` hands the stages it decided
to run: each stage is one task on one CPU (a stage marked ``exclusive``, the Table 9 timings, asks for
a whole node's CPUs so nothing runs beside it). The stages write their outputs themselves, exactly as
in-process, so every file (and table) is the one the sequential run writes; on a cluster of several
machines the output folder must therefore be on a file system that every node mounts at the same path.

Without an address the pool starts a Ray instance of its own on this machine and stops it at the end
(:class:`visnav.cluster.RaySession`); with an address it joins that cluster and leaves it running. Ray is
imported only when a pool is entered, so a run without ``--ray`` never loads it.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from visnav.cluster import RaySession

WAIT_S = 1.0
"""How long one poll for finished tasks blocks, so Ctrl-C is seen promptly."""


def _timed(init: Callable[[], None] | None, fn: Callable[[], Any]) -> float:
    """Runs ``fn`` in a Ray worker; returns its wall seconds (the queueing time is not the stage's)."""
    if init is not None:
        init()
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


class RayPool:
    """Ray tasks for the stages of one job; a context manager that starts (or joins) Ray and stops it.

    Args:
        address: a running cluster's address (``HOST:PORT``, as ``ray start --head`` prints), or ``None``
            for a Ray instance of this process on this machine (:class:`visnav.cluster.RaySession`).
        num_cpus: CPUs of the local instance (default: the machine's); ignored with an address.
        object_store_bytes: object store of the local instance (the stages pass no data, so small).
        init: called in the worker before each stage (e.g. the torch thread count).
    """

    def __init__(self, address: str | None = None, num_cpus: int | None = None,
                 object_store_bytes: int = 200 * 2**20, init: Callable[[], None] | None = None) -> None:
        self.session = RaySession(address, num_cpus, object_store_bytes)
        self.init = init
        self._ray: Any = None
        self._remote: Any = None
        self._exclusive_cpus = 1
        self._pending: dict[Any, str] = {}

    def __enter__(self) -> RayPool:
        self._ray = self.session.__enter__().ray
        self._exclusive_cpus = self.session.largest_node_cpus
        self._remote = self._ray.remote(_timed)
        return self

    def __exit__(self, *exc: Any) -> None:
        try:
            for ref in self._pending:
                self._ray.cancel(ref, force=True)
        except Exception:  # noqa: BLE001 - cancelling is best effort; the shutdown below ends the workers anyway
            pass
        self._pending.clear()
        self.session.__exit__()

    @property
    def cpus(self) -> int:
        """CPUs of the cluster (how many one-CPU stages run at once)."""
        return self.session.cpus

    def submit(self, name: str, fn: Callable[[], Any], exclusive: bool = False) -> None:
        """Starts ``fn`` (a stage's ``run``) as a task, on a whole node's CPUs when ``exclusive``."""
        ref = self._remote.options(num_cpus=self._exclusive_cpus if exclusive else 1, name=name,
                                   max_retries=0).remote(self.init, fn)
        self._pending[ref] = name

    def pending(self) -> int:
        """How many submitted stages have not been collected by :meth:`finished`."""
        return len(self._pending)

    def finished(self) -> list[tuple[str, float | None, BaseException | None]]:
        """Waits up to :data:`WAIT_S` for submitted stages; returns those that ended.

        Returns:
            ``(name, wall seconds, None)`` of each stage that succeeded and ``(name, None, error)`` of each
            that raised (the error as the stage raised it, where Ray can rebuild it).
        """
        if not self._pending:
            return []
        done, _ = self._ray.wait(list(self._pending), num_returns=1, timeout=WAIT_S)
        ended = []
        for ref in done:
            name = self._pending.pop(ref)
            try:
                ended.append((name, float(self._ray.get(ref, timeout=60)), None))
            except Exception as exc:  # noqa: BLE001 - a failed stage is reported by the pipeline, not raised here
                cause = getattr(exc, "cause", None)
                ended.append((name, None, cause if isinstance(cause, BaseException) else exc))
        return ended
