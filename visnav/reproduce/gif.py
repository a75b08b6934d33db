"""Episode GIFs: the camera view beside the top-down map, one frame per decision (subsampled)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import imageio.v3 as iio
import numpy as np

from visnav.eval.records import EpisodeTrace
from visnav.eval.runner import AgentFactory, TraceLabels, run_batch, suite_vector_env
from visnav.sim.suite import get_suite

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
