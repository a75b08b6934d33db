"""Evaluation building blocks for the reproduction: any agent over suite groups, as JSONL records.

:func:`evaluate_agent` drives an agent over the instances of one suite (or ``SUITE/GROUP``) and
returns :class:`~visnav.eval.records.EpisodeTrace` records, with the per-episode loop of
:func:`visnav.eval.runner.run_episode`. Beyond :func:`visnav.eval.runner.evaluate` it

* records the policy's **training seed** in ``trace.seed`` (the unit of the statistics; the env's
  noise seed goes to ``extra["env_seed"]``), so that :func:`visnav.eval.metrics.seed_scores` sees seeds;
* evaluates **continuous-control** agents (SAC, DDPG: ``agent.continuous`` is True): the env executes
  the continuous command and the record holds its nearest discrete action
  (:func:`visnav.agents.nearest_discrete_action`) so that stability and decision accuracy are defined;
* can cap episodes at ``max_steps`` decisions (the smoke preset; a capped episode is a timeout).

:func:`evaluate_to_jsonl` writes the records atomically (a stage output that exists is complete).
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from visnav.envs.nav_env import VisNavEnv
from visnav.envs.scenario_source import Instance
from visnav.envs.suite_source import SuiteSource, suite_env_kwargs
from visnav.eval.records import EpisodeTrace, read_jsonl, write_jsonl
from visnav.eval.runner import AgentFactory, run_episode
from visnav.sim.suite import SuiteInstance, get_suite


class _InOrder:
    """Hands out the given suite instances in order, one per reset."""

    def __init__(self, source: SuiteSource) -> None:
        self.source = source
        self.next = 0

    def draw(self, rng: np.random.Generator) -> Instance:
        inst = self.source.instance(self.next % len(self.source))
        self.next += 1
        return inst


class _ContinuousAgent:
    """Records the nearest discrete action of a continuous agent's command; keeps the command."""

    def __init__(self, agent: Any) -> None:
        self.agent = agent
        self.command: np.ndarray | None = None
        if callable(getattr(agent, "value", None)):
            self.value = agent.value

    def reset(self) -> None:
        self.agent.reset()

    def act(self, obs: dict[str, np.ndarray], deterministic: bool = True) -> int:
        self.command = np.asarray(self.agent.act(obs, deterministic=deterministic), dtype=np.float32)
        return int(self.agent.discrete_action(self.command))


class _CommandEnv:
    """The env as :func:`run_episode` sees it, stepping with the continuous agent's last command."""

    def __init__(self, env: VisNavEnv, agent: _ContinuousAgent) -> None:
        self._env, self._agent = env, agent

    def __getattr__(self, name: str) -> Any:
        return getattr(self._env, name)

    def step(self, action: int):
        del action  # the discrete label only goes into the record
        return self._env.step(self._agent.command)


def instance_groups(specs: Sequence[SuiteInstance]) -> Iterator[tuple[dict[str, Any], list[SuiteInstance]]]:
    """Consecutive runs of instances sharing their env kwargs (one env per run)."""
    key, batch, kwargs = None, [], {}
    for inst in specs:
        k = json.dumps(inst.env_kwargs, sort_keys=True)
        if k != key and batch:
            yield kwargs, batch
            batch = []
        key, kwargs = k, dict(inst.env_kwargs)
        batch.append(inst)
    if batch:
        yield kwargs, batch


def evaluate_agent(agent_factory: AgentFactory, suite: str, split: str = "test", episodes: int | None = None,
                   algo: str = "agent", train_seed: int = 0, env_seed: int = 0,
                   expert_factory: AgentFactory | None = None, env_kwargs: dict[str, Any] | None = None,
                   max_steps: int | None = None, progress: bool = False,
                   on_episode: Callable[[EpisodeTrace], None] | None = None) -> list[EpisodeTrace]:
    """Evaluates an agent greedily on the first ``episodes`` instances of ``suite``/``split``.

    Args:
        agent_factory: builds the agent for an env (once per run of instances sharing env kwargs);
            a loaded policy is ``lambda env: agent``, the planner is ``PlannerAgent``.
        suite: ``sim``, ``extreme``, ``robustness``, ``urban`` or ``SUITE/GROUP``.
        split: ``train`` or ``test``.
        episodes: the first this many instances in suite order (``None``: all).
        algo: label stored in ``trace.algo``.
        train_seed: training seed of the policy, stored in ``trace.seed``.
        env_seed: episode ``k`` resets the env with ``env_seed + k`` (the same noise for every agent).
        expert_factory: labeller of the expert action (the classical planner) for accuracy/recall.
        env_kwargs: env options for every episode on top of the instance's (the policy's camera).
        max_steps: cap on decisions per episode (``None``: the env's time limit only).
        progress: show a progress bar.
        on_episode: called with each finished trace.

    Returns:
        One trace per episode, in suite order.
    """
    specs = get_suite(suite, split)[:episodes] if episodes is not None else get_suite(suite, split)
    traces: list[EpisodeTrace] = []
    bar = tqdm(total=len(specs), desc=f"{algo} on {suite}", unit="ep", disable=not progress, leave=False)
    k = 0
    for kwargs, instances in instance_groups(specs):
        merged = {**kwargs, **(env_kwargs or {})}
        probe = VisNavEnv(layout="suite", **suite_env_kwargs(instances[0], **merged))
        env = VisNavEnv(config=probe.cfg, source=_InOrder(SuiteSource(probe.cfg, instances)))
        probe.close()
        agent = agent_factory(env)
        expert = expert_factory(env) if expert_factory is not None else None
        driven: Any = env
        if getattr(agent, "continuous", False):
            agent = _ContinuousAgent(agent)
            driven = _CommandEnv(env, agent)
        for _ in instances:
            trace = run_episode(driven, agent, expert, algo, env_seed + k, suite, split, max_steps=max_steps)
            trace.extra["env_seed"] = env_seed + k
            trace.seed = int(train_seed)
            traces.append(trace)
            if on_episode is not None:
                on_episode(trace)
            k += 1
            bar.update(1)
        env.close()
    bar.close()
    return traces


def atomic_write_jsonl(path: str | Path, traces: Sequence[EpisodeTrace]) -> Path:
    """Writes ``traces`` to ``path`` through a temporary file and a rename (all or nothing)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        write_jsonl(tmp, traces)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def evaluate_to_jsonl(path: str | Path, agent_factory: AgentFactory, suite: str, **kwargs: Any) -> list[EpisodeTrace]:
    """:func:`evaluate_agent` into the JSONL file ``path``; when ``path`` exists, its records instead.

    The file is written once the whole evaluation is done (atomically), so an interrupted stage
    leaves no file and is redone on resume.
    """
    path = Path(path)
    if path.exists():
        return read_jsonl(path)
    traces = evaluate_agent(agent_factory, suite, **kwargs)
    atomic_write_jsonl(path, traces)
    return traces
