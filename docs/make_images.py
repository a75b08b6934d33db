"""Regenerate the README/docs pictures: camera view, depth and top-down map per layout kind.

Run: ``.venv/bin/python docs/make_images.py`` (writes docs/images/*.png).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import gymnasium as gym
import numpy as np

import visnav  # noqa: F401
from visnav.demo import lane_keeper_action

OUT = Path(__file__).parent / "images"
LAYOUTS = {
    "straight": ("VisNav-Straight-v0", {"n_dynamic": 2}),
    "curve": ("VisNav-Curve-v0", {"s_bend": True}),
    "dense": ("VisNav-Dense-v0", {}),
    "urban": ("VisNav-Urban-v0", {}),
    "tunnel": ("VisNav-Straight-v0", {"lighting": "tunnel"}),
}


def panel(env_id: str, kwargs: dict, seed: int, steps: int) -> np.ndarray:
    env = gym.make(env_id, render_mode="rgb_array", width=160, height=120, **kwargs)
    obs, _ = env.reset(seed=seed)
    for _ in range(steps):
        obs, _, term, trunc, _ = env.step(lane_keeper_action(obs))
        if term or trunc:
            break
    cam = env.unwrapped.camera_image()
    cam = cv2.resize(cam, (480, 360), interpolation=cv2.INTER_NEAREST)
    depth = cv2.resize(obs["depth"][0], (480, 360), interpolation=cv2.INTER_NEAREST)
    depth = cv2.applyColorMap(255 - depth, cv2.COLORMAP_VIRIDIS)[..., ::-1]
    top = env.unwrapped.map_image(size=360, window=30.0)
    return np.concatenate([cam, depth, top], axis=1)


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    for name, (env_id, kwargs) in LAYOUTS.items():
        img = panel(env_id, kwargs, seed=3, steps=20)
        cv2.imwrite(str(OUT / f"layout_{name}.png"), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
        print("wrote", OUT / f"layout_{name}.png")


if __name__ == "__main__":
    main()
