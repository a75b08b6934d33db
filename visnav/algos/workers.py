"""Rollout workers for a trainer: Ray actors, each holding one object of the trainer in its own process.

:class:`WorkerPool` starts ``n`` actors of one CPU each in a :class:`visnav.cluster.RaySession`; actor ``i``
builds its object with ``factory(i, step)`` (a picklable callable: Ray sends it by reference to its module)
and answers method calls on it. The trainer calls every worker and gathers the answers in worker order
(:meth:`WorkerPool.call_all`, synchronous updates), or keeps one call in flight per worker and takes the
answers as they come (:meth:`WorkerPool.submit`, :meth:`WorkerPool.next_answer`, asynchronous updates).

A worker that dies (killed, out of memory, its node lost) is replaced by a fresh actor built with
``factory(i, step)`` at the trainer's current step, and the call it was answering is sent again to the
replacement: the trainer sees one answer per call, never a lost or a doubled one. An exception raised by
the object's method is not a death: it reaches the trainer as the original exception.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from visnav.cluster import RaySession
from visnav.config import ConfigError

ANSWER_TIMEOUT_S = 900.0
"""The longest a call may take before the trainer gives up on the worker (a hang, not a slow update)."""
MAX_RESTARTS = 3
"""Replacements per worker before the run gives up (a worker that dies every time is a bug, not bad luck)."""


class _Host:
    """The actor: one object built by the factory, and its methods called by name."""

    def __init__(self, factory: Callable[[int, int], Any], index: int, step: int) -> None:
        self.obj = factory(index, step)

    def call(self, method: str, *args: Any) -> Any:
        return getattr(self.obj, method)(*args)


class WorkerPool:
    """``n`` one-CPU Ray actors, each holding ``factory(i, step)``; dead ones are replaced (see the module).

    Args:
        session: the entered Ray session.
        factory: builds worker ``i``'s object at trainer step ``step`` (it runs inside the actor).
        n: number of workers.
        step: the trainer's step at the start.
        on_restart: called with ``(index, reason)`` after a dead worker was replaced.

    Raises:
        ConfigError: the cluster has fewer CPUs than ``n`` (the actors would wait for them forever).
    """

    def __init__(self, session: RaySession, factory: Callable[[int, int], Any], n: int, step: int = 0,
                 on_restart: Callable[[int, str], None] | None = None) -> None:
        self.ray = session.ray
        if session.cpus < n:
            raise ConfigError(f"workers: {n} workers need {n} CPUs, the Ray cluster has {session.cpus}")
        self.factory = factory
        self.on_restart = on_restart
        self._actor = self.ray.remote(num_cpus=1, max_restarts=0)(_Host)
        self.workers = [self._actor.remote(factory, i, step) for i in range(n)]
        self.restarts = [0] * n
        self._pending: dict[Any, tuple[int, str, tuple[Any, ...]]] = {}

    def __len__(self) -> int:
        return len(self.workers)

    def put(self, value: Any) -> Any:
        """``value`` in the object store, once for every worker that reads it."""
        return self.ray.put(value)

    def call_all(self, step: int, method: str, *args: Any) -> list[Any]:
        """Calls ``method(*args)`` on every worker; returns the answers in worker order.

        ``step`` is the trainer's step, at which a replacement for a dead worker is built.
        """
        refs = [w.call.remote(method, *args) for w in self.workers]
        return [self._answer(i, ref, step, method, args) for i, ref in enumerate(refs)]

    def submit(self, index: int, method: str, *args: Any) -> None:
        """Sends ``method(*args)`` to worker ``index`` without waiting (see :meth:`next_answer`)."""
        self._pending[self.workers[index].call.remote(method, *args)] = (index, method, args)

    def next_answer(self, step: int) -> tuple[int, Any]:
        """Waits for the first answer of the submitted calls; returns ``(worker index, answer)``."""
        while True:
            done, _ = self.ray.wait(list(self._pending), num_returns=1, timeout=ANSWER_TIMEOUT_S)
            if not done:
                raise RuntimeError(f"no rollout worker answered in {ANSWER_TIMEOUT_S:.0f} s")
            index, method, args = self._pending.pop(done[0])
            try:
                return index, self.ray.get(done[0], timeout=ANSWER_TIMEOUT_S)
            except self.ray.exceptions.RayActorError as exc:
                self._replace(index, step, exc)
                self.submit(index, method, *args)

    def _answer(self, index: int, ref: Any, step: int, method: str, args: tuple[Any, ...]) -> Any:
        while True:
            try:
                return self.ray.get(ref, timeout=ANSWER_TIMEOUT_S)
            except self.ray.exceptions.RayActorError as exc:
                self._replace(index, step, exc)
                ref = self.workers[index].call.remote(method, *args)
            except self.ray.exceptions.GetTimeoutError as exc:
                raise RuntimeError(f"rollout worker {index} did not answer in {ANSWER_TIMEOUT_S:.0f} s") from exc

    def _replace(self, index: int, step: int, exc: BaseException) -> None:
        cause = getattr(exc, "cause", None)
        if isinstance(cause, Exception) and not isinstance(cause, self.ray.exceptions.RayError):
            raise cause  # the object's constructor raised: a bug or bad input, not a death
        self.restarts[index] += 1
        if self.restarts[index] > MAX_RESTARTS:
            raise RuntimeError(f"rollout worker {index} died {self.restarts[index]} times; the last time: "
                               f"{str(exc).splitlines()[0]}") from exc
        self.ray.kill(self.workers[index], no_restart=True)
        self.workers[index] = self._actor.remote(self.factory, index, step)
        if self.on_restart is not None:
            self.on_restart(index, type(exc).__name__)

    def close(self) -> None:
        """Ends the workers (and with them the calls in flight)."""
        self._pending.clear()
        for worker in self.workers:
            self.ray.kill(worker, no_restart=True)
