"""Runs the independent stages of a job as Ray tasks (``visnav reproduce --ray [ADDR]``).

:class:`RayPool` is the pool :func:`visnav.reproduce.pipeline.run_stages` hands the stages it decided
to run: each stage is one task on one CPU (a stage marked ``exclusive``, the Table 9 timings, asks for
a whole node's CPUs so nothing runs beside it). The stages write their outputs themselves, exactly as
in-process, so every file (and table) is the one the sequential run writes; on a cluster of several
machines the output folder must therefore be on a file system that every node mounts at the same path.

Without an address the pool starts a Ray instance of its own on this machine: its CPUs, bound to
127.0.0.1, no dashboard, its temporary files in a folder it creates; leaving the ``with`` block (also on
Ctrl-C or SIGTERM) shuts it down and removes that folder. With an address it joins that cluster and
leaves it running. Ray is imported here only, and only when a pool is made, so a run without ``--ray``
never loads it.
"""

from __future__ import annotations

import os
import secrets
import shutil
import signal
import tempfile
import time
from collections.abc import Callable
from typing import Any

_TOKEN = secrets.token_hex(32)
"""The auth token of the local Ray instances of this process."""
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
            for a Ray instance of this process on this machine.
        num_cpus: CPUs of the local instance (default: the machine's); ignored with an address.
        object_store_bytes: object store of the local instance (the stages pass no data, so small).
        init: called in the worker before each stage (e.g. the torch thread count).
    """

    def __init__(self, address: str | None = None, num_cpus: int | None = None,
                 object_store_bytes: int = 200 * 2**20, init: Callable[[], None] | None = None) -> None:
        self.address = address
        self.num_cpus = num_cpus or os.cpu_count() or 1
        self.object_store_bytes = object_store_bytes
        self.init = init
        self._temp: str | None = None
        self._ray: Any = None
        self._remote: Any = None
        self._exclusive_cpus = 1
        self._pending: dict[Any, str] = {}
        self._old_sigterm: Any = None
        self._saved_env: dict[str, str | None] = {}
        self._cluster_flag: bool | None = None

    def __enter__(self) -> RayPool:
        if self.address is None:
            # Ray turns on token authentication for a local instance and, without a token, writes one to
            # ~/.ray/auth_token and leaves it there: this one is held in the environment (the daemons and
            # workers inherit it), one per process, as Ray caches the first it reads
            self._env(RAY_AUTH_TOKEN=os.environ.get("RAY_AUTH_TOKEN") or _TOKEN)
        import ray  # lazy: only --ray pays for importing Ray (seconds, ~0.8 GB of processes)
        from ray._private import ray_constants

        self._ray = ray
        try:
            if self.address is None:
                # Ray turns 127.0.0.1 into the machine's address unless it takes itself for no cluster (its
                # switch for laptops, read when it resolves the address): then all its servers use the loopback
                self._cluster_flag = ray_constants.ENABLE_RAY_CLUSTER
                ray_constants.ENABLE_RAY_CLUSTER = False
                # Ray's own sockets and logs live here, so nothing is left in /tmp/ray after the run
                self._temp = tempfile.mkdtemp(prefix="visnav-ray-", dir=_short_temp())
                ray.init(address="local", num_cpus=self.num_cpus, include_dashboard=False,
                         _node_ip_address="127.0.0.1", object_store_memory=self.object_store_bytes,
                         _temp_dir=self._temp, configure_logging=False, log_to_driver=True)
            else:
                ray.init(address=self.address, configure_logging=False, log_to_driver=True)
        except BaseException:
            self.__exit__()
            raise
        if signal.getsignal(signal.SIGTERM) in (signal.SIG_DFL, None):
            # a plain kill would skip the shutdown below and leave the raylet behind
            self._old_sigterm = signal.signal(signal.SIGTERM, _raise_interrupt)
        nodes = [n for n in ray.nodes() if n.get("Alive")]
        self._exclusive_cpus = max([int(n.get("Resources", {}).get("CPU", 1)) for n in nodes] or [1])
        self._remote = ray.remote(_timed)
        return self

    def __exit__(self, *exc: Any) -> None:
        if self._ray is None:
            self._restore_env()
            return
        try:
            for ref in self._pending:
                self._ray.cancel(ref, force=True)
        except Exception:  # noqa: BLE001 - cancelling is best effort; the shutdown below ends the workers anyway
            pass
        self._pending.clear()
        self._ray.shutdown()
        if self._cluster_flag is not None:
            from ray._private import ray_constants

            ray_constants.ENABLE_RAY_CLUSTER = self._cluster_flag
            self._cluster_flag = None
        if self._old_sigterm is not None:
            signal.signal(signal.SIGTERM, self._old_sigterm)
            self._old_sigterm = None
        if self._temp is not None:
            shutil.rmtree(self._temp, ignore_errors=True)
            self._temp = None
        self._restore_env()

    def _restore_env(self) -> None:
        for key, value in self._saved_env.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
        self._saved_env.clear()

    def _env(self, **values: str) -> None:
        """Sets environment variables until the pool is left."""
        for key, value in values.items():
            self._saved_env.setdefault(key, os.environ.get(key))
            os.environ[key] = value

    @property
    def cpus(self) -> int:
        """CPUs of the cluster (how many one-CPU stages run at once)."""
        return int(self._ray.cluster_resources().get("CPU", 1))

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


def _short_temp() -> str:
    """The temporary folder, or ``/tmp`` when it is too long: Ray's sockets lie ~70 characters below it, and a
    socket's path has at most 107 bytes."""
    base = tempfile.gettempdir()
    return "/tmp" if len(base.encode()) > 36 and os.path.isdir("/tmp") else base


def _raise_interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt(f"signal {signum}")

