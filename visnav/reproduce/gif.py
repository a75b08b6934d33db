"""Episode GIFs: the camera view beside the top-down map, one frame per decision (subsampled), each with a
caption strip (scenario, step, action, outcome), and the choice of an episode that shows the task."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import cv2
import imageio.v3 as iio
import numpy as np

from visnav.eval.records import ACTION_NAMES, EpisodeTrace
from visnav.eval.runner import AgentFactory, TraceLabels, run_batch, suite_vector_env
from visnav.sim.suite import find_instance, get_suite

DECISION_HZ = 15


def record_episode(agent_factory: AgentFactory, suite: str, split: str = "test", index: int = 0,
                   env_kwargs: dict[str, Any] | None = None, seed: int = 0,
                   max_steps: int | None = None) -> tuple[list[np.ndarray], EpisodeTrace]:
    """Drives instance ``index`` of ``suite``/``split`` greedily and renders every decision.

    The episode is :func:`visnav.eval.runner.run_batch`'s (the loop of every evaluation) on a vector
    env of one instance, rendered after the reset and after each step. The frame after the last step
    is dropped: the vector env has already reset the instance to its next scenario (same-step
    autoreset), so the frames are the scene before each decision.

    Args:
        agent_factory: ``env -> agent``.
        suite: ``sim``, ``extreme``, ``robustness``, ``urban`` or ``SUITE/GROUP``.
        split: ``test`` or ``train``.
        index: which instance of the split.
        env_kwargs: env options on top of the instance's (the policy's camera).
        seed: the env's reset seed.
        max_steps: cap on decisions.

    Returns:
        One frame per decision (camera beside map, (H, W, 3) uint8, the first after the reset) and
        the episode's trace.
    """
    kwargs = {**get_suite(suite, split)[index].env_kwargs, **(env_kwargs or {})}
    env = suite_vector_env(suite, split, 1, kwargs, render_mode="rgb_array")
    frames: list[np.ndarray] = []
    try:
        agent = agent_factory(env)
        (episode,) = run_batch(env, agent, [seed], [index], max_steps=max_steps,
                               labels=TraceLabels(suite, split, "gif"), on_step=lambda e: frames.append(e.render()))
    finally:
        env.close()
    return frames[:episode.trace.n_steps], episode.trace


def write_gif(frames: list[np.ndarray], path: str | Path, max_frames: int = 120) -> Path:
    """Writes ``frames`` as a looping GIF, keeping at most ``max_frames`` (evenly spaced, last included).

    The frame duration keeps real time: ``stride / 15`` s per frame.
    """
    if not frames:
        raise ValueError("no frames to write")
    stride = max(1, int(np.ceil(len(frames) / max_frames)))
    picked = frames[::stride]
    if len(frames) > 1 and picked[-1] is not frames[-1]:
        picked.append(frames[-1])
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp.gif")
    iio.imwrite(tmp, np.stack(picked), duration=1000.0 * stride / DECISION_HZ, loop=0)
    os.replace(tmp, path)
    return path


CAPTION_HEIGHT = 36
"""Pixels of the strip added below each frame for its two caption lines."""
NEAR_M = 1.0
"""An obstacle or kerb closer than this (centre to surface, metres) counts as a close pass in :func:`showcase`."""


def outcome(trace: EpisodeTrace) -> str:
    """How the episode ended, in words: ``success``, ``collision (KIND)`` or ``timeout``."""
    if trace.success:
        return "success"
    if trace.collision:
        return f"collision ({trace.collision_kind})" if trace.collision_kind else "collision"
    return "timeout" if trace.timeout else "ended"


def caption_frames(frames: list[np.ndarray], trace: EpisodeTrace) -> list[np.ndarray]:
    """The frames with a black strip below: the scenario and its conditions, and ``step k/N``, the action
    chosen at that step and the episode's outcome (frame ``k`` is the scene before decision ``k``)."""
    instance = find_instance(trace.scenario_id)
    scene = (f"{trace.scenario_id}: {instance.layout_kind}, obstacles {instance.obstacle_type}, "
             f"{instance.n_dynamic} moving, {instance.lighting}, {instance.weather}")
    out = []
    for k, frame in enumerate(frames):
        canvas = np.zeros((frame.shape[0] + CAPTION_HEIGHT, frame.shape[1], 3), dtype=np.uint8)
        canvas[:frame.shape[0]] = frame
        action = ACTION_NAMES[int(trace.action[k])] if k < trace.n_steps else "-"
        status = f"step {k + 1}/{trace.n_steps}  action {action}  outcome: {outcome(trace)}"
        for row, text in enumerate((scene, status)):
            cv2.putText(canvas, text, (4, frame.shape[0] + 14 + 16 * row), cv2.FONT_HERSHEY_SIMPLEX, 0.42,
                        (255, 255, 255), 1, cv2.LINE_AA)
        out.append(canvas)
    return out


def showcase(traces: list[EpisodeTrace]) -> int:
    """The position in ``traces`` of an episode that shows the task: a success in a scene with obstacles,
    in daylight without rain or fog, on a dense-obstacle road, with the most decisions closer than
    :data:`NEAR_M` to an obstacle (a close pass that ended well), preferred in that order; ties go
    to the first. With no success at all, the first episode."""
    def merit(trace: EpisodeTrace) -> tuple:
        instance = find_instance(trace.scenario_id)
        near = int(np.count_nonzero(np.nan_to_num(np.asarray(trace.clearance, dtype=np.float64), nan=np.inf) < NEAR_M))
        return (bool(trace.success), instance.obstacle_type != "none" or instance.n_dynamic > 0,
                instance.lighting == "day" and instance.weather == "sunny", instance.layout_kind == "dense", near)

    if not traces:
        raise ValueError("no episodes to choose from")
    scores = [merit(t) for t in traces]
    return max(range(len(traces)), key=lambda k: (scores[k], -k))


def captioned_gif(agent_factory: AgentFactory, suite: str, path: str | Path, split: str = "test", index: int = 0,
                  seed: int = 0, env_kwargs: dict[str, Any] | None = None, max_frames: int = 120,
                  max_steps: int | None = None) -> EpisodeTrace:
    """:func:`record_episode` of instance ``index`` (reset seed ``seed``) written to ``path`` as a GIF with
    :func:`caption_frames`' captions; returns the episode's trace."""
    frames, trace = record_episode(agent_factory, suite, split, index, env_kwargs, seed=seed, max_steps=max_steps)
    write_gif(caption_frames(frames, trace), path, max_frames)
    return trace
