"""The main job until training lands: drive a few episodes with a scripted lane keeper.

The scripted policy reads only the observation: it steers against the heading error and the
cross-track error from the ``state`` vector and brakes when the depth image shows something
close ahead. It is a smoke test of the whole pipeline, not a navigation method.
"""

from __future__ import annotations

import math
from pathlib import Path

import gymnasium as gym
import imageio.v3 as iio
import numpy as np
from tqdm import tqdm

import visnav  # noqa: F401
from visnav.sim.robot import ACTION_STEER_DEG

DEMO_ENVS = ("VisNav-Straight-v0", "VisNav-Curve-v0", "VisNav-Dense-v0", "VisNav-Urban-v0")


def lane_keeper_action(obs: dict[str, np.ndarray], brake_distance: float = 1.2, depth_range: float = 20.0) -> int:
    """Scripted action: proportional steering on heading and cross-track error, brake if close."""
    state = obs["state"]
    heading_err = math.atan2(float(state[4]), float(state[5]))
    cte = float(state[6])
    steer = math.degrees(-1.6 * heading_err - 1.2 * cte)
    if "depth" in obs:
        d = obs["depth"][0]
        h, w = d.shape
        # rows at the horizon only see the floor far away, so anything near there is an obstacle
        centre = d[h // 2 - max(1, h // 8) : h // 2 + 1, w * 3 // 8 : w * 5 // 8]
        if centre.size and centre.min() * depth_range / 255.0 < brake_distance:
            return 5
    return int(np.argmin(np.abs(ACTION_STEER_DEG[:5] - steer)))


def run_demo(out: Path, episodes_per_env: int = 1, seed: int = 0, width: int = 64, height: int = 64) -> dict:
    """Drive ``episodes_per_env`` episodes on each layout; write a GIF and a top-down PNG each.

    Returns:
        Summary per environment ID: return, steps, success, and the written files.
    """
    out.mkdir(parents=True, exist_ok=True)
    summary = {}
    for env_id in tqdm(DEMO_ENVS, desc="demo episodes", unit="env"):
        env = gym.make(env_id, render_mode="rgb_array", width=width, height=height)
        for ep in range(episodes_per_env):
            obs, info = env.reset(seed=seed + ep)
            frames = [env.render()]
            total = 0.0
            steps = 0
            while True:
                obs, reward, term, trunc, info = env.step(lane_keeper_action(obs))
                total += reward
                steps += 1
                if steps % 2 == 0:
                    frames.append(env.render())
                if term or trunc:
                    break
            frames.append(env.render())
            name = f"{env_id.split('-')[1].lower()}_ep{ep}"
            gif = out / f"{name}.gif"
            iio.imwrite(gif, np.stack(frames), duration=1000 * 2 / 15, loop=0)
            png = out / f"{name}_map.png"
            iio.imwrite(png, env.unwrapped.map_image(size=512, window=None))
            summary[f"{env_id}#{ep}"] = {
                "return": round(total, 2), "steps": steps, "success": info["success"],
                "collision": info["collision_kind"], "gif": str(gif), "map": str(png),
            }
        env.close()
    return summary
