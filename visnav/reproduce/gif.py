"""Episode GIFs: the camera view beside the top-down map, one frame per decision (subsampled)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import imageio.v3 as iio
import numpy as np

from visnav.envs.nav_env import VisNavEnv
from visnav.envs.suite_source import SuiteSource, suite_env_kwargs
from visnav.eval.runner import AgentFactory
from visnav.reproduce.evaluation import _InOrder
from visnav.sim.suite import get_suite

DECISION_HZ = 15


def record_episode(agent_factory: AgentFactory, suite: str, split: str = "test", index: int = 0,
                   env_kwargs: dict[str, Any] | None = None, seed: int = 0,
                   max_steps: int | None = None) -> tuple[list[np.ndarray], dict[str, Any]]:
    """Drives instance ``index`` of ``suite``/``split`` greedily and renders every decision.

    Returns:
        The frames (camera beside map, (H, W, 3) uint8, the first before any action) and the final
        ``info`` plus ``steps``.
    """
    inst = get_suite(suite, split)[index]
    merged = {**inst.env_kwargs, **(env_kwargs or {})}
    probe = VisNavEnv(layout="suite", **suite_env_kwargs(inst, **merged))
    env = VisNavEnv(config=probe.cfg, source=_InOrder(SuiteSource(probe.cfg, [inst])), render_mode="rgb_array")
    probe.close()
    try:
        agent = agent_factory(env)
        obs, info = env.reset(seed=seed)
        agent.reset()
        frames = [env.render()]
        steps = 0
        while True:
            action = agent.act(obs, deterministic=True)
            obs, _, term, trunc, info = env.step(action)
            frames.append(env.render())
            steps += 1
            if term or trunc or (max_steps is not None and steps >= max_steps):
                break
    finally:
        env.close()
    return frames, {**info, "steps": steps, "instance": inst.id}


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
