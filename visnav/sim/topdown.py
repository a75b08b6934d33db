"""Top-down map view (for ``render()``, videos and docs): ground, obstacles, path, robot."""

from __future__ import annotations

import math

import cv2
import numpy as np

from visnav.sim import world as W
from visnav.sim.conditions import PALETTE

_PALETTE_U8 = np.clip(PALETTE * 255.0, 0, 255).astype(np.uint8)


def _ground_image(world: W.World) -> np.ndarray:
    """Whole-world RGB ground image at raster resolution (rows = +y up after the flip)."""
    cached = world.meta.get("_ground_rgb")
    if cached is not None:
        return cached
    mat = world.raster & W.MAT_MASK
    img = _PALETTE_U8[mat]
    roof = (world.raster & W.ROOF_BIT) > 0
    img[roof] = (img[roof] * 0.55 + np.array([40, 40, 45]) * 0.45).astype(np.uint8)
    world.meta["_ground_rgb"] = img
    return img


def top_down(
    world: W.World,
    obstacles: np.ndarray,
    robot_pose: tuple[float, float, float] | None = None,
    size: int = 256,
    window: float | None = 24.0,
    trail: np.ndarray | None = None,
) -> np.ndarray:
    """Draw the map view.

    Args:
        world: the instance (ground raster, path, goal).
        obstacles: current obstacle table (moving agents where they are now).
        robot_pose: ``(x, y, yaw)``; ``None`` draws no robot.
        size: output image side in pixels.
        window: side of the square area shown, in metres, centred on the robot; ``None`` shows
            the whole world.
        trail: optional (K, 2) positions driven so far.

    Returns:
        (size, size, 3) uint8 RGB image, north up.
    """
    ground = _ground_image(world)
    h, w = ground.shape[:2]
    cell = world.cell
    x0, y0 = world.raster_origin
    if window is None or robot_pose is None:
        span = max(w, h) * cell
        cx = x0 + w * cell / 2
        cy = y0 + h * cell / 2
    else:
        span = window
        cx, cy = robot_pose[0], robot_pose[1]
    scale = size / span  # pixels per metre
    # affine map from raster cells to output pixels (y flipped so north is up)
    m = np.array([
        [scale * cell, 0.0, (x0 - cx) * scale + size / 2],
        [0.0, -scale * cell, size / 2 - (y0 - cy) * scale],
    ])
    interp = cv2.INTER_NEAREST if scale * cell >= 1 else cv2.INTER_AREA
    if interp == cv2.INTER_AREA:
        # warpAffine has no area filter: shrink first
        factor = 1.0 / (scale * cell)
        small = cv2.resize(ground, (max(1, int(w / factor)), max(1, int(h / factor))), interpolation=cv2.INTER_AREA)
        m[:, :2] *= factor
        ground = small
    out = cv2.warpAffine(ground, m, (size, size), flags=cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT,
                         borderValue=tuple(int(v) for v in _PALETTE_U8[W.MAT_GRASS]))

    def px(x: float, y: float) -> tuple[int, int]:
        return int(round((x - cx) * scale + size / 2)), int(round(size / 2 - (y - cy) * scale))

    path_pts = np.array([px(x, y) for x, y in world.path[::5, :2]] + [px(*world.path[-1, :2])], dtype=np.int32)
    cv2.polylines(out, [path_pts.reshape(-1, 1, 2)], False, (60, 160, 255), max(1, size // 200), cv2.LINE_AA)
    if trail is not None and len(trail) > 1:
        tp = np.array([px(x, y) for x, y in trail], dtype=np.int32)
        cv2.polylines(out, [tp.reshape(-1, 1, 2)], False, (255, 80, 200), max(1, size // 160), cv2.LINE_AA)
    for o in obstacles:
        if o[W.OBS_ACTIVE] == 0 or o[W.OBS_ZBASE] > 1.0:
            continue
        colour = tuple(int(c * 255) for c in o[W.OBS_R : W.OBS_B + 1])
        if o[W.OBS_SHAPE] == 0:
            cv2.circle(out, px(o[W.OBS_X], o[W.OBS_Y]), max(1, int(round(o[W.OBS_HL] * scale))), colour, -1,
                       cv2.LINE_AA)
        else:
            c, s = math.cos(o[W.OBS_YAW]), math.sin(o[W.OBS_YAW])
            hl, hw = o[W.OBS_HL], o[W.OBS_HW]
            corners = [px(o[W.OBS_X] + c * a * hl - s * b * hw, o[W.OBS_Y] + s * a * hl + c * b * hw)
                       for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
            cv2.fillConvexPoly(out, np.array(corners, dtype=np.int32), colour, cv2.LINE_AA)
    gx, gy = px(*world.goal)
    cv2.circle(out, (gx, gy), max(2, int(0.3 * scale)), (255, 215, 0), max(1, size // 200), cv2.LINE_AA)
    if robot_pose is not None:
        rx, ry = px(robot_pose[0], robot_pose[1])
        rad = max(2, int(round(0.25 * scale)))
        cv2.circle(out, (rx, ry), rad, (230, 30, 30), -1, cv2.LINE_AA)
        hx = int(round(rx + math.cos(robot_pose[2]) * rad * 2))
        hy = int(round(ry - math.sin(robot_pose[2]) * rad * 2))
        cv2.line(out, (rx, ry), (hx, hy), (255, 255, 255), max(1, size // 200), cv2.LINE_AA)
    return out
