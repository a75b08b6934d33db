"""Regenerate the README/docs pictures: camera view, depth and top-down map per layout kind.

Run: ``.venv/bin/python docs/make_images.py`` (writes docs/images/*.png).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import gymnasium as gym
import numpy as np

import visnav  # noqa: F401
from visnav.eval.scripted import lane_keeper_action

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




WEATHERS = ("sunny", "rain", "fog")
LIGHTINGS = ("day", "night", "tunnel")
NOISES = {
    "clean": {},
    "Gaussian SNR 20 dB": {"rgb_snr_db": 20.0},
    "salt & pepper d=0.03": {"salt_pepper_density": 0.03},
    "depth noise 0.3 m at 20 m": {"depth_sigma_at_range": 0.3},
}
SCENE = {"obstacle_type": "cone", "n_static": 3, "n_dynamic": 2, "tunnel": True, "route_length": 50.0}


def frame_before_tunnel(weather: str, lighting: str, noise: dict, distance: float) -> tuple[np.ndarray, np.ndarray]:
    """Camera and depth frames ``distance`` metres before the tunnel entrance (negative: inside),
    with the robot placed on its lane centreline there."""
    from visnav.sim import kernels as K

    env = gym.make("VisNav-Straight-v0", width=160, height=120, weather=weather, lighting=lighting, noise=noise,
                   **SCENE)
    env.reset(seed=21)
    u = env.unwrapped
    path = u.instance.world.path
    i = int(np.searchsorted(path[:, 3], u.instance.world.tunnels[0][0] - distance))
    u.sim.robot[0, K.R_X], u.sim.robot[0, K.R_Y], u.sim.robot[0, K.R_YAW] = path[i, :3]
    u.sim.robot[0, K.R_SEG] = i
    u.sim.reset_instance(0, keep_pose=True)
    obs = u._observation()  # noqa: SLF001 - docs script: render the placed robot's sensors
    return np.ascontiguousarray(obs["rgb"].transpose(1, 2, 0)), obs["depth"][0]


def label(img: np.ndarray, text: str) -> np.ndarray:
    img = img.copy()
    cv2.rectangle(img, (0, 0), (img.shape[1], 22), (0, 0, 0), -1)
    cv2.putText(img, text, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
    return img


def gallery() -> None:
    rows = []
    for lighting in LIGHTINGS:
        row = []
        for weather in WEATHERS:
            cam, _ = frame_before_tunnel(weather, lighting, {}, -2.0 if lighting == "tunnel" else 6.0)
            row.append(label(cv2.resize(cam, (320, 240), interpolation=cv2.INTER_NEAREST), f"{weather} / {lighting}"))
        rows.append(np.concatenate(row, axis=1))
    cv2.imwrite(str(OUT / "gallery_conditions.png"), cv2.cvtColor(np.concatenate(rows, axis=0), cv2.COLOR_RGB2BGR))
    tiles = []
    for name, noise in NOISES.items():
        cam, depth = frame_before_tunnel("sunny", "day", noise, 6.0)
        cam = label(cv2.resize(cam, (320, 240), interpolation=cv2.INTER_NEAREST), name)
        d = cv2.applyColorMap(255 - cv2.resize(depth, (320, 240), interpolation=cv2.INTER_NEAREST),
                              cv2.COLORMAP_VIRIDIS)[..., ::-1]
        tiles.append(np.concatenate([cam, d], axis=0))
    cv2.imwrite(str(OUT / "gallery_noise.png"), cv2.cvtColor(np.concatenate(tiles, axis=1), cv2.COLOR_RGB2BGR))
    print("wrote", OUT / "gallery_conditions.png", OUT / "gallery_noise.png")


if __name__ == "__main__":
    main()
    gallery()
