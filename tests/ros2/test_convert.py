"""Messages ↔ arrays: images of every encoding, depth, poses, the route and the state the policy sees."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from visnav.eval.runner import suite_vector_env
from visnav.ros2 import messages as M
from visnav.ros2.convert import (
    DepthCoding,
    MessageError,
    RouteTracker,
    battery_fraction,
    battery_message,
    decode_rgb,
    odometry_message,
    odometry_state,
    path_array,
    path_message,
    quaternion_yaw,
    rgb_message,
    seconds,
    to_time,
    twist_to_wheels,
    wheels_to_twist,
    yaw_quaternion,
)
from visnav.sim import kernels as K
from visnav.sim.camera import CameraConfig
from visnav.sim.robot import discrete_wheel_table

CAMERA = CameraConfig(width=24, height=16)


def _rgb(seed: int = 0, h: int = 16, w: int = 24) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, size=(3, h, w), dtype=np.uint8)


@pytest.mark.parametrize("encoding", ["rgb8", "bgr8"])
def test_colour_round_trip(encoding: str) -> None:
    rgb = _rgb()
    msg = rgb_message(rgb, to_time(1.0), encoding=encoding)
    assert msg.encoding == encoding and msg.step == 3 * 24
    hwc = np.frombuffer(msg.data, np.uint8).reshape(16, 24, 3)
    assert np.array_equal(hwc[..., 0], rgb[0] if encoding == "rgb8" else rgb[2])  # channel order as named
    assert np.array_equal(decode_rgb(msg, 24, 16), rgb)
    received = M.Image.deserialize(msg.serialize())  # as a reader gets it: data as a list of ints
    assert np.array_equal(decode_rgb(received, 24, 16), rgb)


def test_colour_resized_to_the_policy_camera_and_padded_rows_skipped() -> None:
    big = np.repeat(np.repeat(_rgb(1, 16, 24), 2, axis=1), 2, axis=2)  # every pixel a 2x2 block
    msg = rgb_message(big, to_time(0))
    assert np.array_equal(decode_rgb(msg, 24, 16), _rgb(1, 16, 24))  # area averaging of equal blocks is exact
    hwc = np.frombuffer(msg.data, np.uint8).reshape(32, 144)
    padded = M.Image(height=32, width=48, encoding="rgb8", step=148,
                     data=np.pad(hwc, ((0, 0), (0, 4)), constant_values=9).tobytes())
    assert np.array_equal(decode_rgb(padded, 48, 32), big)


def test_depth_32fc1_round_trip_is_exact_and_marks_no_return() -> None:
    coding = DepthCoding(CAMERA)
    code = np.random.default_rng(2).integers(0, 256, size=(1, 16, 24)).astype(np.uint8)
    code[0, 0, :3] = (0, 255, 1)
    msg = coding.message(code, to_time(0))
    z = np.frombuffer(msg.data, "<f4").reshape(16, 24)
    assert math.isnan(z[0, 0]) and math.isinf(z[0, 1]) and z[0, 1] > 0  # REP 118: NaN no return, +inf too far
    centre = z[8, 12] if code[0, 8, 12] not in (0, 255) else None
    if centre is not None:  # z-depth is shorter than the ray distance off the optical axis
        assert centre <= code[0, 8, 12] / 255 * CAMERA.depth_range + 1e-6
    assert np.array_equal(coding.decode(M.Image.deserialize(msg.serialize())), code)


def test_depth_16uc1_millimetres_within_one_code() -> None:
    coding = DepthCoding(CAMERA)
    code = np.random.default_rng(3).integers(1, 255, size=(1, 16, 24)).astype(np.uint8)
    msg = coding.message(code, to_time(0), encoding="16UC1")
    assert msg.step == 48 and len(msg.data) == 16 * 48
    back = coding.decode(msg)
    assert np.abs(back.astype(int) - code).max() <= 1
    assert np.mean(back == code) > 0.95


def test_depth_special_values_and_resize() -> None:
    coding = DepthCoding(CameraConfig(width=24, height=16, depth_range=20.0))
    z = np.full((32, 48), 5.0, dtype=np.float32)
    z[0, 0], z[0, 2], z[0, 4], z[0, 6] = np.nan, np.inf, -np.inf, 0.0
    msg = M.Image(height=32, width=48, encoding="32FC1", step=192, data=z.tobytes())
    out = coding.decode(msg)[0]
    assert out.shape == (16, 24)
    assert (out[0, 0], out[0, 1], out[0, 2], out[0, 3]) == (0, 255, 0, 0)  # nearest-pixel resize keeps them apart
    centre = 255 * 5.0 * coding.ray[8, 12] / 20.0
    assert abs(int(out[8, 12]) - centre) <= 0.5
    big_endian = M.Image(height=32, width=48, encoding="32FC1", is_bigendian=1, step=192,
                         data=z.astype(">f4").tobytes())
    assert np.array_equal(coding.decode(big_endian), coding.decode(msg))
    mm = M.Image(height=16, width=24, encoding="16UC1", step=48, data=np.zeros((16, 24), "<u2").tobytes())
    assert not coding.decode(mm).any()  # 0 mm: no return


@pytest.mark.parametrize("msg, reason", [
    (M.Image(height=16, width=24, encoding="mono8", step=24, data=bytes(384)), "encoding 'mono8'"),
    (M.Image(height=16, width=24, encoding="rgb8", step=72, data=bytes(100)), "needs 1152 bytes, got 100"),
    (M.Image(height=16, width=24, encoding="rgb8", step=40, data=bytes(640)), "row step of 40"),
    (M.Image(height=0, width=24, encoding="rgb8", step=72, data=b""), "24x0"),
])
def test_bad_colour_images_say_why(msg: M.Image, reason: str) -> None:
    with pytest.raises(MessageError, match=reason):
        decode_rgb(msg, 24, 16)


def test_bad_depth_images_say_why() -> None:
    coding = DepthCoding(CAMERA)
    with pytest.raises(MessageError, match="encoding 'rgb8' is not one of 32FC1, 16UC1"):
        coding.decode(M.Image(height=16, width=24, encoding="rgb8", step=72, data=bytes(1152)))
    with pytest.raises(MessageError, match="needs 1536 bytes"):
        coding.decode(M.Image(height=16, width=24, encoding="32FC1", step=96, data=bytes(10)))


def test_bad_poses_routes_and_batteries_say_why() -> None:
    odom = odometry_message(1.0, 2.0, 0.0, 1.0, 0.0, to_time(0))
    odom.pose.pose.position.x = float("nan")
    with pytest.raises(MessageError, match="not finite"):
        odometry_state(odom)
    with pytest.raises(MessageError, match="not a rotation"):
        quaternion_yaw(M.Quaternion(0.0, 0.0, 0.0, 0.0))
    with pytest.raises(MessageError, match="at least 2 poses"):
        path_array(M.Path(poses=[M.PoseStamped()]))
    with pytest.raises(MessageError, match="at one point"):
        path_array(M.Path(poses=[M.PoseStamped(), M.PoseStamped()]))
    with pytest.raises(MessageError, match="not a fraction"):
        battery_fraction(M.BatteryState())  # percentage NaN: unknown


@given(st.floats(-math.pi + 1e-9, math.pi))
def test_yaw_survives_the_quaternion(yaw: float) -> None:
    assert quaternion_yaw(yaw_quaternion(yaw)) == pytest.approx(yaw, abs=1e-12)


@given(st.floats(-4, 4), st.floats(-20, 20), st.floats(0.05, 5))
def test_twist_and_wheels_are_inverse(v: float, omega: float, track: float) -> None:
    left, right = twist_to_wheels(v, omega, track)
    assert wheels_to_twist(left, right, track) == pytest.approx((v, omega), abs=1e-9)


def test_discrete_actions_as_twists_are_exact() -> None:
    """The paper's actions: 2.0/0, 1.75/±1.25, 1.5/±2.5, brake 0/0; back to the same wheel speeds, bit for bit."""
    table = discrete_wheel_table(2.0)
    twists = [wheels_to_twist(left, right, 0.4) for left, right in table]
    assert twists == [(2.0, 0.0), (1.75, 1.25), (1.75, -1.25), (1.5, 2.5), (1.5, -2.5), (0.0, 0.0)]
    assert [twist_to_wheels(v, w, 0.4) for v, w in twists] == [tuple(row) for row in table.tolist()]


def test_stamps() -> None:
    assert (to_time(12.5).sec, to_time(12.5).nanosec) == (12, 500_000_000)
    assert seconds(to_time(3.000000001)) == pytest.approx(3.000000001, abs=1e-12)


def test_route_tracker_gives_the_env_observation() -> None:
    """From the messages the simulator peer sends, the node rebuilds the env's own state and route, exactly."""
    env = suite_vector_env("sim", "test", 1, {"observation_keys": ["rgb", "depth", "state", "route"]})
    rng = np.random.default_rng(0)
    compared = 0
    for k in (0, 7, 14):
        obs, _ = env.reset(seed=[1000 + k], options={"instances": [k]})
        n = int(env.sim.worlds.path_n[0])
        tracker = RouteTracker(path_array(M.Path.deserialize(path_message(env.sim.worlds.path[0, :n],
                                                                          to_time(0)).serialize())))
        for _ in range(40):
            r = env.sim.robot[0]
            odom = odometry_message(r[K.R_X], r[K.R_Y], r[K.R_YAW], r[K.R_SPEED], r[K.R_OMEGA], to_time(0))
            battery = battery_fraction(battery_message(r[K.R_BATT], to_time(0)))
            got = tracker.observe(*odometry_state(M.Odometry.deserialize(odom.serialize())), battery,
                                  ("state", "route"))
            np.testing.assert_allclose(got["state"], obs["state"][0], atol=1e-6)
            np.testing.assert_allclose(got["route"], obs["route"][0], atol=1e-6)
            compared += 1
            obs, _, terminated, truncated, _ = env.step(rng.choice([0, 0, 0, 1, 2], size=1))
            if terminated[0] or truncated[0]:
                break
    env.close()
    assert compared > 60


def test_route_heading_from_positions_and_quaternions_of_any_length() -> None:
    """Planners often leave a path's orientations at identity: the heading comes from the positions. A repeated
    pose adds no segment. A quaternion of length 2 is the same rotation."""
    poses = [M.PoseStamped(pose=M.Pose(position=M.Point(x=float(i), y=float(i)))) for i in (0, 1, 1, 2, 3)]
    path = path_array(M.Path(poses=poses))
    assert len(path) == 4
    np.testing.assert_allclose(path[:, 2], math.pi / 4)
    np.testing.assert_allclose(path[:, 3], np.arange(4) * math.sqrt(2))
    q = yaw_quaternion(2.0)
    assert quaternion_yaw(M.Quaternion(2 * q.x, 2 * q.y, 2 * q.z, 2 * q.w)) == pytest.approx(2.0, abs=1e-12)
