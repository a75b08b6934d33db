"""The message structs are ROS 2's on the wire: the same CDR bytes as rosbags' ROS 2 serialisation."""

from __future__ import annotations

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from visnav.ros2 import messages as M
from visnav.ros2.convert import battery_message, odometry_message, path_message, rgb_message, to_time


def _samples() -> list:
    t = to_time(12.345678901)
    path = np.array([[0.0, 0.0, 0.1, 0.0], [1.0, 0.2, 0.2, 1.02], [2.0, 0.5, 0.3, 2.06]])
    rgb = np.arange(3 * 4 * 5, dtype=np.uint8).reshape(3, 4, 5)
    return [
        t, M.Header(stamp=t, frame_id="camera_link"), M.String(data='{"end": "goal"}'), M.Clock(clock=t),
        odometry_message(1.5, -2.25, 0.7, 1.75, -1.25, t), path_message(path, t), rgb_message(rgb, t),
        battery_message(0.8125, t),
        M.TwistStamped(header=M.Header(stamp=t, frame_id="base_link"),
                       twist=M.Twist(linear=M.Vector3(x=1.5), angular=M.Vector3(z=2.5))),
        M.TFMessage(transforms=[M.TransformStamped(header=M.Header(stamp=t, frame_id="odom"),
                                                   child_frame_id="base_link",
                                                   transform=M.Transform(translation=M.Vector3(x=1.0, y=2.0)))]),
    ]


@pytest.mark.parametrize("store", [Stores.ROS2_HUMBLE, Stores.ROS2_JAZZY])
def test_every_message_has_ros2_layout(store) -> None:
    typestore = get_typestore(store)
    for msg in _samples() + [cls() for cls in M.ALL_TYPES]:
        raw = msg.serialize()
        name = M.ros_type(type(msg))
        decoded = typestore.deserialize_cdr(raw, name)  # fails or misreads on any layout difference
        assert bytes(typestore.serialize_cdr(decoded, name)) == raw, name
        assert raw[:4] == b"\x00\x01\x00\x00"  # plain CDR, little endian: what ROS 2 writes


def test_values_survive_rosbags_reading() -> None:
    typestore = get_typestore(Stores.ROS2_HUMBLE)
    odom = typestore.deserialize_cdr(odometry_message(1.5, -2.25, 0.7, 1.75, -1.25, to_time(3.5)).serialize(),
                                     "nav_msgs/msg/Odometry")
    assert (odom.pose.pose.position.x, odom.pose.pose.position.y) == (1.5, -2.25)
    assert (odom.twist.twist.linear.x, odom.twist.twist.angular.z) == (1.75, -1.25)
    assert (odom.header.stamp.sec, odom.header.stamp.nanosec, odom.header.frame_id) == (3, 500_000_000, "odom")
    image = typestore.deserialize_cdr(rgb_message(np.full((3, 2, 3), 7, np.uint8), to_time(0)).serialize(),
                                      "sensor_msgs/msg/Image")
    assert (image.height, image.width, image.encoding, image.step, len(image.data)) == (2, 3, "rgb8", 9, 18)


def test_ros_type_names() -> None:
    assert M.ros_type(M.Image) == "sensor_msgs/msg/Image"
    assert M.Twist.__idl_typename__ == "geometry_msgs::msg::dds_::Twist_"
    assert M.ros_type(M.TFMessage) == "tf2_msgs/msg/TFMessage"
