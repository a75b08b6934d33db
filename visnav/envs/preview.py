"""A picture of one suite instance: what the robot sees at the start, its whole world and its parameters."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from visnav.envs.core import side_by_side
from visnav.envs.nav_env import VisNavEnv
from visnav.envs.suite_source import suite_env_kwargs
from visnav.sim.suite import find_instance


def render_instance_png(instance_id: str, out_path: str | Path, width: int = 160, height: int = 120,
                        map_size: int = 512) -> Path:
    """Write a PNG of one suite instance: the first-person camera view at the start (with the
    instance's own noise, if any) beside the whole-world top-down map, and a caption with its
    parameters.

    Args:
        instance_id: suite id, e.g. ``sim-0042``.
        out_path: PNG file to write (parent folders are created).
        width: camera width in pixels.
        height: camera height in pixels.
        map_size: side of the top-down map in pixels.

    Returns:
        The path written.

    Raises:
        KeyError: unknown id.
    """
    si = find_instance(instance_id)
    env = VisNavEnv(layout="suite", render_mode="rgb_array", **suite_env_kwargs(si, width=width, height=height))
    try:
        env.reset(seed=0)
        image = side_by_side(env.camera_image(), env.map_image(size=map_size, window=None))
        route = env.instance.world.route_length if env.instance is not None else si.route_length
    finally:
        env.close()
    lines = [
        f"{si.id}  {si.suite}/{si.group}  split={si.split}  layout={si.layout}  obstacles={si.obstacle_type}",
        f"lighting={si.lighting}  weather={si.weather}  n_dynamic={si.n_dynamic}  seed={si.seed}  "
        f"route={route:.1f} m",
    ]
    if si.env_kwargs:
        lines.append(f"env_kwargs={si.env_kwargs}")
    line_h = 22
    caption = np.zeros((line_h * len(lines) + 8, image.shape[1], 3), dtype=np.uint8)
    for k, text in enumerate(lines):
        cv2.putText(caption, text, (6, line_h * (k + 1)), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1,
                    cv2.LINE_AA)
    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(out), cv2.cvtColor(np.concatenate([image, caption], axis=0), cv2.COLOR_RGB2BGR)):
        raise OSError(f"could not write {out}")
    return out
