"""Between ROS 2 messages and visnav's arrays: images, depth, poses, the route, the commands.

Everything here is free of any transport: the drive node, the simulator peer and the MCAP log use
the same functions, so a frame published by ``visnav ros2 sim`` decodes to the observation the env
itself gives.

Conventions (REP 103 / 105 / 118):

* Images are ``sensor_msgs/Image`` rows of pixels: colour ``rgb8`` or ``bgr8``; depth ``32FC1``
  (metres) or ``16UC1`` (millimetres) along the optical axis (z-depth). visnav's own depth is the
  distance along each pixel's ray, coded ``round(255·min(d, range)/range)`` with 0 an invalid return;
  the conversion goes through the pinhole camera's ray lengths. A depth of NaN, 0 or −∞ is an invalid
  return (code 0); +∞ is beyond range (code 255).
* Poses are in the ``odom`` frame, x forward and y left of the robot (``base_link``), yaw about z.
* A command is a ``geometry_msgs/Twist``: ``linear.x`` forward speed (m/s), ``angular.z`` yaw rate
  (rad/s) of the differential drive, ``left = v − ω·track/2`` and ``right = v + ω·track/2``.

Every decoder raises :class:`MessageError`, whose text is the reason, for a message it cannot use
(an unknown encoding, a size that does not add up, a NaN pose).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import cv2
import numpy as np

from visnav.envs.action import ACTION_PARTS
from visnav.envs.config import EnvConfig
from visnav.envs.route import route_offsets
from visnav.ros2 import messages as M
from visnav.sim import kernels as K
from visnav.sim.camera import CameraConfig
from visnav.sim.geometry import polyline_headings, project_on_path

COLOUR_ENCODINGS = ("rgb8", "bgr8")
DEPTH_ENCODINGS = ("32FC1", "16UC1")


class MessageError(ValueError):
    """A message that cannot be used; its text says why."""


# --------------------------------------------------------------------------- time and poses


def to_time(seconds: float) -> M.Time:
    """``builtin_interfaces/Time`` of a time in seconds (≥ 0)."""
    ns = int(round(seconds * 1e9))
    return M.Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def seconds(stamp: M.Time) -> float:
    """A ``builtin_interfaces/Time`` in seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


def yaw_quaternion(yaw: float) -> M.Quaternion:
    """The rotation ``yaw`` about z as a quaternion."""
    return M.Quaternion(x=0.0, y=0.0, z=math.sin(0.5 * yaw), w=math.cos(0.5 * yaw))


def quaternion_yaw(q: M.Quaternion) -> float:
    """The yaw (rotation about z, in (−π, π]) of a quaternion of any length; raises :class:`MessageError` if it is
    not finite or has no length."""
    values = (q.x, q.y, q.z, q.w)
    if not all(map(math.isfinite, values)) or sum(v * v for v in values) < 1e-12:
        raise MessageError(f"orientation {values} is not a rotation")
    x, y, z, w = values  # both terms scale with the squared length, so atan2 needs no normalising
    return math.atan2(2.0 * (w * z + x * y), w * w + x * x - y * y - z * z)


def wheels_to_twist(left: float, right: float, track: float) -> tuple[float, float]:
    """``(v, ω)`` of differential-drive wheel speeds (m/s) on a track of ``track`` metres."""
    return 0.5 * (left + right), (right - left) / track


def twist_to_wheels(v: float, omega: float, track: float) -> tuple[float, float]:
    """Left and right wheel speeds (m/s) of a forward speed and yaw rate: the inverse of :func:`wheels_to_twist`."""
    half = 0.5 * omega * track
    return v - half, v + half


def twist(v: float, omega: float) -> M.Twist:
    """A planar ``geometry_msgs/Twist``."""
    return M.Twist(linear=M.Vector3(x=float(v)), angular=M.Vector3(z=float(omega)))


class CommandTwist:
    """The ``Twist`` of an agent's command under an action mode (its own copy of the mode's state, e.g. the
    interpolation's smoothing, so the env's is untouched)."""

    def __init__(self, env_cfg: EnvConfig) -> None:
        self.part = ACTION_PARTS[env_cfg.action.mode](env_cfg.action, env_cfg.robot, 1)
        self.track = env_cfg.robot.track_width

    def reset(self) -> None:
        self.part.reset(0)

    def __call__(self, command: Any) -> M.Twist:
        left, right = self.part.wheels(np.asarray(command)[None])[0]
        return twist(*wheels_to_twist(float(left), float(right), self.track))


def odometry_message(x: float, y: float, yaw: float, v: float, omega: float, stamp: M.Time,
                     frame: str = "odom", child: str = "base_link") -> M.Odometry:
    """``nav_msgs/Odometry`` of a planar pose and its body-frame velocity."""
    pose = M.Pose(position=M.Point(x=float(x), y=float(y)), orientation=yaw_quaternion(yaw))
    return M.Odometry(header=M.Header(stamp=stamp, frame_id=frame), child_frame_id=child,
                      pose=M.PoseWithCovariance(pose=pose), twist=M.TwistWithCovariance(twist=twist(v, omega)))


def odometry_state(msg: M.Odometry) -> tuple[float, float, float, float, float]:
    """``(x, y, yaw, v, ω)`` of an odometry message; :class:`MessageError` when a value is not finite."""
    p, t = msg.pose.pose.position, msg.twist.twist
    values = (p.x, p.y, t.linear.x, t.angular.z)
    if not all(map(math.isfinite, values)):
        raise MessageError(f"odometry holds a value that is not finite (x, y, v, ω = {values})")
    return p.x, p.y, quaternion_yaw(msg.pose.pose.orientation), t.linear.x, t.angular.z


def transform_message(x: float, y: float, yaw: float, stamp: M.Time, frame: str = "odom",
                      child: str = "base_link", z: float = 0.0) -> M.TransformStamped:
    """The ``geometry_msgs/TransformStamped`` of a planar pose of ``child`` in ``frame``."""
    return M.TransformStamped(header=M.Header(stamp=stamp, frame_id=frame), child_frame_id=child,
                              transform=M.Transform(translation=M.Vector3(x=float(x), y=float(y), z=float(z)),
                                                    rotation=yaw_quaternion(yaw)))


def battery_message(fraction: float, stamp: M.Time) -> M.BatteryState:
    """``sensor_msgs/BatteryState`` with the charge as ``percentage`` (0–1, as the message defines it)."""
    return M.BatteryState(header=M.Header(stamp=stamp, frame_id="base_link"), percentage=float(fraction),
                          power_supply_status=2, present=True)  # 2: discharging


def battery_fraction(msg: M.BatteryState) -> float:
    """The charge (0–1) of a battery message; :class:`MessageError` when it holds none."""
    p = msg.percentage
    if not math.isfinite(p) or not 0.0 <= p <= 1.0:
        raise MessageError(f"battery percentage {p} is not a fraction in [0, 1]")
    return float(p)


# --------------------------------------------------------------------------- the route


def path_message(path: np.ndarray, stamp: M.Time, frame: str = "odom") -> M.Path:
    """``nav_msgs/Path`` of a visnav path (rows ``x, y, heading, s``): one pose per row, facing along it."""
    header = M.Header(stamp=stamp, frame_id=frame)
    poses = [M.PoseStamped(header=header, pose=M.Pose(position=M.Point(x=float(x), y=float(y)),
                                                       orientation=yaw_quaternion(float(h))))
             for x, y, h in np.asarray(path)[:, :3].tolist()]
    return M.Path(header=header, poses=poses)


def path_array(msg: M.Path) -> np.ndarray:
    """The ``(P, 4)`` rows ``x, y, heading, s`` of a route: ``s`` the distance along it, the heading that of the
    route's own direction at each pose (as the simulator's, from the positions: many planners leave the poses'
    orientations at identity).

    Raises:
        MessageError: fewer than two poses, a position that is not finite, or every pose at one point.
    """
    if len(msg.poses) < 2:
        raise MessageError(f"a route needs at least 2 poses, got {len(msg.poses)}")
    xy = np.array([(p.pose.position.x, p.pose.position.y) for p in msg.poses], dtype=np.float64)
    if not np.isfinite(xy).all():
        raise MessageError("the route holds a position that is not finite")
    step = np.hypot(np.diff(xy[:, 0]), np.diff(xy[:, 1]))
    keep = np.concatenate([[True], step > 1e-9])  # repeated poses: no direction between them
    xy, step = xy[keep], step[keep[1:]]
    if len(xy) < 2:
        raise MessageError("every pose of the route is at one point")
    s = np.concatenate([[0.0], np.cumsum(step)])
    return np.column_stack([xy, polyline_headings(xy[:, 0], xy[:, 1]), s])


# --------------------------------------------------------------------------- images


def rgb_message(rgb: np.ndarray, stamp: M.Time, frame: str = "camera_link", encoding: str = "rgb8") -> M.Image:
    """``sensor_msgs/Image`` of a visnav colour frame ``(3, H, W)`` uint8, as ``rgb8`` or ``bgr8``."""
    if encoding not in COLOUR_ENCODINGS:
        raise ValueError(f"colour encoding {encoding!r} is not one of {COLOUR_ENCODINGS}")
    hwc = np.ascontiguousarray(np.moveaxis(rgb, 0, -1)[..., ::-1] if encoding == "bgr8" else np.moveaxis(rgb, 0, -1))
    h, w = hwc.shape[:2]
    return M.Image(header=M.Header(stamp=stamp, frame_id=frame), height=h, width=w, encoding=encoding,
                   is_bigendian=0, step=3 * w, data=hwc.tobytes())


def _pixels(msg: M.Image, dtype: np.dtype, channels: int) -> np.ndarray:
    """The message's pixels as an ``(H, W, channels)`` array of ``dtype`` (rows of ``step`` bytes)."""
    dtype = np.dtype(dtype).newbyteorder(">" if msg.is_bigendian else "<")
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    row = w * channels * dtype.itemsize
    if h < 1 or w < 1:
        raise MessageError(f"{msg.encoding} image of {w}x{h} pixels")
    if step < row:
        raise MessageError(f"{msg.encoding} image of width {w} has a row step of {step} bytes, below {row}")
    data = msg.data
    raw = data if isinstance(data, bytes | bytearray | memoryview) else bytes(data)
    if len(raw) != step * h:
        raise MessageError(f"{msg.encoding} image of {w}x{h} with step {step} needs {step * h} bytes, got {len(raw)}")
    rows = np.frombuffer(raw, dtype=np.uint8).reshape(h, step)[:, :row]
    return rows.view(dtype).reshape(h, w, channels).astype(dtype.newbyteorder("="), copy=False)


def decode_rgb(msg: M.Image, width: int, height: int) -> np.ndarray:
    """A colour image as visnav's ``(3, height, width)`` uint8 frame (resized with area averaging if needed)."""
    if msg.encoding not in COLOUR_ENCODINGS:
        raise MessageError(f"colour image encoding {msg.encoding!r} is not one of {', '.join(COLOUR_ENCODINGS)}")
    hwc = _pixels(msg, np.uint8, 3)
    if msg.encoding == "bgr8":
        hwc = hwc[..., ::-1]
    if hwc.shape[:2] != (height, width):
        hwc = cv2.resize(np.ascontiguousarray(hwc), (width, height), interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(np.moveaxis(hwc, -1, 0))


class DepthCoding:
    """z-depth images ↔ visnav's ray-distance depth code, for one pinhole camera.

    Args:
        camera: the camera (its resolution, field of view and ``depth_range``).
    """

    def __init__(self, camera: CameraConfig) -> None:
        self.camera = camera
        u, v = camera.pixel_rays(np.arange(camera.width), np.arange(camera.height))
        self.ray = np.sqrt(1.0 + u[None, :] ** 2 + v[:, None] ** 2)  # ray length per metre of z-depth

    def message(self, depth: np.ndarray, stamp: M.Time, frame: str = "camera_link",
                encoding: str = "32FC1") -> M.Image:
        """``sensor_msgs/Image`` of a visnav depth frame ``(1, H, W)`` uint8: ``32FC1`` metres (NaN for an invalid
        return, +∞ beyond range) or ``16UC1`` millimetres (0 for an invalid return, the range's depth beyond it)."""
        code = np.asarray(depth).reshape(self.ray.shape)
        z = code * (self.camera.depth_range / 255.0) / self.ray
        h, w = z.shape
        if encoding == "32FC1":
            z = z.astype(np.float32)
            z[code == 0] = np.nan
            z[code == 255] = np.inf
            data, step = z.astype("<f4").tobytes(), 4 * w
        elif encoding == "16UC1":
            mm = np.round(z * 1000.0).astype("<u2")
            data, step = mm.tobytes(), 2 * w
        else:
            raise ValueError(f"depth encoding {encoding!r} is not one of {DEPTH_ENCODINGS}")
        return M.Image(header=M.Header(stamp=stamp, frame_id=frame), height=h, width=w, encoding=encoding,
                       is_bigendian=0, step=step, data=data)

    def decode(self, msg: M.Image) -> np.ndarray:
        """A depth image as visnav's ``(1, H, W)`` uint8 depth code at this camera's resolution (nearest-pixel
        resize, so no depth is averaged across an edge)."""
        if msg.encoding == "32FC1":
            z = _pixels(msg, np.float32, 1)[..., 0].astype(np.float64)
        elif msg.encoding == "16UC1":
            z = _pixels(msg, np.uint16, 1)[..., 0] * 1e-3
            z[z == 0] = np.nan
        else:
            raise MessageError(f"depth image encoding {msg.encoding!r} is not one of {', '.join(DEPTH_ENCODINGS)}")
        cam = self.camera
        if z.shape != (cam.height, cam.width):
            z = cv2.resize(z, (cam.width, cam.height), interpolation=cv2.INTER_NEAREST)
        with np.errstate(invalid="ignore"):
            distance = np.minimum(z * self.ray, cam.depth_range)
            code = np.round(255.0 * distance / cam.depth_range)
            code[~(z > 0)] = 0  # NaN, zero and negative depths: no return
        return code.astype(np.uint8)[None]


# --------------------------------------------------------------------------- the state observation


class RouteTracker:
    """The ``state`` and ``route`` observations of a robot on a route, as visnav's simulator computes them.

    The projection on the route searches near the previous decision's segment (as the simulator does), so
    a tracker follows one route from its start; :meth:`reset` starts a new one.

    Args:
        path: the route's rows ``x, y, heading, s`` (:func:`path_array`).
    """

    WINDOW = 30  # segments searched either side of the last one (the simulator's window)

    def __init__(self, path: np.ndarray) -> None:
        self.path = np.ascontiguousarray(path, dtype=np.float64)
        self.goal = self.path[-1, :2].copy()
        self.segment = 0

    def observe(self, x: float, y: float, yaw: float, v: float, omega: float, battery: float,
                keys: Sequence[str]) -> dict[str, np.ndarray]:
        """The ``state`` (8,) and, if in ``keys``, ``route`` float32 observations of a robot pose and velocity."""
        n = len(self.path)
        seg, s, cte = project_on_path(self.path, n, x, y, self.segment, self.WINDOW)
        self.segment = seg
        robot = np.zeros(K.ROBOT_COLS)
        robot[[K.R_X, K.R_Y, K.R_YAW, K.R_SPEED, K.R_OMEGA, K.R_BATT]] = x, y, yaw, v, omega, battery
        state = np.zeros(8, dtype=np.float32)
        K.state_vector(robot, self.path, n, self.goal, seg, cte, state)
        out = {"state": state}
        if "route" in keys:
            out["route"] = route_offsets(self.path, s, x, y, yaw)
        return out
