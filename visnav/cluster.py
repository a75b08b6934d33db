"""A Ray instance for one command: started on this machine (loopback only) or joined at an address.

``visnav train --workers``, ``visnav reproduce --ray`` and ``visnav sweep --ray`` open a :class:`RaySession`
and leave it when they end. Without an address the session starts a Ray instance of its own: the machine's
CPUs (or ``num_cpus``), every server bound to 127.0.0.1, no dashboard, a small object store, and its
sockets, logs and spill files in a temporary folder it creates. Leaving the ``with`` block, also on Ctrl-C
or SIGTERM, shuts it down and removes that folder, so no Ray process, port or file outlives the command.
With an address it joins that cluster (as ``ray start --head`` printed it) and leaves it running.

Ray is imported only when a session is entered: a command that does not ask for Ray never loads it.
"""

from __future__ import annotations

import os
import secrets
import shutil
import signal
import tempfile
from typing import Any

_TOKEN = secrets.token_hex(32)
"""The auth token of the local Ray instances of this process."""


class RaySession:
    """Starts (or joins) Ray on ``__enter__`` and stops it on ``__exit__``; ``ray`` is the imported module.

    Args:
        address: a running cluster's address (``HOST:PORT``), or ``None`` for a Ray instance of this process on
            this machine.
        num_cpus: CPUs of the local instance (default: the machine's); ignored with an address.
        object_store_bytes: object store of the local instance.
    """

    def __init__(self, address: str | None = None, num_cpus: int | None = None,
                 object_store_bytes: int = 200 * 2**20) -> None:
        self.address = address
        self.num_cpus = num_cpus or os.cpu_count() or 1
        self.object_store_bytes = object_store_bytes
        self.ray: Any = None
        self._temp: str | None = None
        self._old_sigterm: Any = None
        self._saved_env: dict[str, str | None] = {}
        self._cluster_flag: bool | None = None

    def __enter__(self) -> RaySession:
        if self.address is None:
            # Ray turns on token authentication for a local instance and, without a token, writes one to
            # ~/.ray/auth_token and leaves it there: this one is held in the environment (the daemons and
            # workers inherit it), one per process, as Ray caches the first it reads
            self._env(RAY_AUTH_TOKEN=os.environ.get("RAY_AUTH_TOKEN") or _TOKEN)
        import ray  # lazy: only a command that asks for Ray pays for importing it (seconds, ~0.8 GB of processes)
        from ray._private import ray_constants

        self.ray = ray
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
            self._old_sigterm = signal.signal(signal.SIGTERM, raise_interrupt)
        return self

    def __exit__(self, *exc: Any) -> None:
        if self.ray is not None:
            self.ray.shutdown()
            self.ray = None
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
        for key, value in self._saved_env.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
        self._saved_env.clear()

    def _env(self, **values: str) -> None:
        """Sets environment variables until the session is left."""
        for key, value in values.items():
            self._saved_env.setdefault(key, os.environ.get(key))
            os.environ[key] = value

    @property
    def cpus(self) -> int:
        """CPUs of the cluster."""
        return int(self.ray.cluster_resources().get("CPU", 1))

    @property
    def largest_node_cpus(self) -> int:
        """CPUs of the largest live node (what a task that must run alone on a node asks for)."""
        nodes = [n for n in self.ray.nodes() if n.get("Alive")]
        return max([int(n.get("Resources", {}).get("CPU", 1)) for n in nodes] or [1])


def _short_temp() -> str:
    """The temporary folder, or ``/tmp`` when it is too long: Ray's sockets lie ~70 characters below it, and a
    socket's path has at most 107 bytes."""
    base = tempfile.gettempdir()
    return "/tmp" if len(base.encode()) > 36 and os.path.isdir("/tmp") else base


def raise_interrupt(signum: int, frame: Any) -> None:
    """A signal handler that ends the program as Ctrl-C does (``KeyboardInterrupt``), so that ``finally`` blocks
    and context managers still clean up on a plain ``kill`` (SIGTERM)."""
    raise KeyboardInterrupt(f"signal {signum}")
