"""The ROS 2 topic names of visnav's nodes, one set for the drive node, the simulator peer and the MCAP files."""

from __future__ import annotations

from dataclasses import dataclass, fields


@dataclass(frozen=True)
class Topics:
    """Topic names (defaults: the usual ones of a ROS 2 robot with an RGB-D camera).

    Attributes:
        rgb: colour image (``sensor_msgs/Image``, rgb8 or bgr8).
        depth: depth image aligned with it (32FC1 metres or 16UC1 millimetres).
        odom: ``nav_msgs/Odometry`` of the robot in the route's frame.
        tf: ``tf2_msgs/TFMessage`` (``odom → base_link → camera_link``).
        battery: ``sensor_msgs/BatteryState``.
        route: ``nav_msgs/Path`` to follow (its last pose is the goal).
        cmd_vel: the command, ``geometry_msgs/Twist``.
        cmd_vel_stamped: the same command as ``geometry_msgs/TwistStamped``, stamped with its colour frame's
            stamp (what the lockstep simulator waits for); empty: none.
        outcome: ``std_msgs/String``, the JSON of an episode's end.
    """

    rgb: str = "/camera/color/image_raw"
    depth: str = "/camera/depth/image_raw"
    odom: str = "/odom"
    tf: str = "/tf"
    battery: str = "/battery_state"
    route: str = "/plan"
    cmd_vel: str = "/cmd_vel"
    cmd_vel_stamped: str = ""
    outcome: str = "/visnav/outcome"

    def names(self) -> list[str]:
        """Every topic named (the empty ones left out)."""
        return [value for f in fields(self) if (value := getattr(self, f.name))]
