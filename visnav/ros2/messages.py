"""The ROS 2 message types visnav speaks, as Cyclone DDS IDL structs with ROS 2's wire names.

ROS 2 maps a message ``pkg/msg/Name`` to the DDS type ``pkg::msg::dds_::Name_`` and serialises it as
plain (final, XCDR1) CDR; these structs follow the standard layouts field by field, so their
``serialize()`` bytes are what ``rmw_cyclonedds_cpp`` writes for the same message (checked against
rosbags' ROS 2 serialisation in the tests). ``ros_type(cls)`` is the ROS name (``sensor_msgs/msg/Image``)
that MCAP schemas and the docs use.

Only the fields ROS defines are here, in ROS's order: a field added or moved would break every peer.
"""

# no `from __future__ import annotations`: cyclonedds resolves the field types at run time
import functools
from dataclasses import dataclass, field

from cyclonedds.idl import IdlStruct
from cyclonedds.idl.annotations import final
from cyclonedds.idl.types import array, float32, float64, int32, sequence, uint8, uint32


@functools.cache
def _typestore():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


def ros_type(cls: type) -> str:
    """The ROS 2 name of a message struct: ``sensor_msgs::msg::dds_::Image_`` → ``sensor_msgs/msg/Image``."""
    pkg, kind, _, name = cls.__idl_typename__.split("::")
    return f"{pkg}/{kind}/{name.rstrip('_')}"


@final
@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32 = 0
    nanosec: uint32 = 0


@final
@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time = field(default_factory=Time)
    frame_id: str = ""


@final
@dataclass
class String(IdlStruct, typename="std_msgs::msg::dds_::String_"):
    data: str = ""


@final
@dataclass
class Vector3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@final
@dataclass
class Point(IdlStruct, typename="geometry_msgs::msg::dds_::Point_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@final
@dataclass
class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0
    w: float64 = 1.0


@final
@dataclass
class Pose(IdlStruct, typename="geometry_msgs::msg::dds_::Pose_"):
    position: Point = field(default_factory=Point)
    orientation: Quaternion = field(default_factory=Quaternion)


@final
@dataclass
class PoseStamped(IdlStruct, typename="geometry_msgs::msg::dds_::PoseStamped_"):
    header: Header = field(default_factory=Header)
    pose: Pose = field(default_factory=Pose)


@final
@dataclass
class PoseWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::PoseWithCovariance_"):
    pose: Pose = field(default_factory=Pose)
    covariance: array[float64, 36] = field(default_factory=lambda: [0.0] * 36)


@final
@dataclass
class Twist(IdlStruct, typename="geometry_msgs::msg::dds_::Twist_"):
    linear: Vector3 = field(default_factory=Vector3)
    angular: Vector3 = field(default_factory=Vector3)


@final
@dataclass
class TwistStamped(IdlStruct, typename="geometry_msgs::msg::dds_::TwistStamped_"):
    header: Header = field(default_factory=Header)
    twist: Twist = field(default_factory=Twist)


@final
@dataclass
class TwistWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::TwistWithCovariance_"):
    twist: Twist = field(default_factory=Twist)
    covariance: array[float64, 36] = field(default_factory=lambda: [0.0] * 36)


@final
@dataclass
class Transform(IdlStruct, typename="geometry_msgs::msg::dds_::Transform_"):
    translation: Vector3 = field(default_factory=Vector3)
    rotation: Quaternion = field(default_factory=Quaternion)


@final
@dataclass
class TransformStamped(IdlStruct, typename="geometry_msgs::msg::dds_::TransformStamped_"):
    header: Header = field(default_factory=Header)
    child_frame_id: str = ""
    transform: Transform = field(default_factory=Transform)


@final
@dataclass
class TFMessage(IdlStruct, typename="tf2_msgs::msg::dds_::TFMessage_"):
    transforms: sequence[TransformStamped] = field(default_factory=list)


@final
@dataclass
class Odometry(IdlStruct, typename="nav_msgs::msg::dds_::Odometry_"):
    header: Header = field(default_factory=Header)
    child_frame_id: str = ""
    pose: PoseWithCovariance = field(default_factory=PoseWithCovariance)
    twist: TwistWithCovariance = field(default_factory=TwistWithCovariance)


@final
@dataclass
class Path(IdlStruct, typename="nav_msgs::msg::dds_::Path_"):
    header: Header = field(default_factory=Header)
    poses: sequence[PoseStamped] = field(default_factory=list)


@final
@dataclass
class Image(IdlStruct, typename="sensor_msgs::msg::dds_::Image_"):
    """``data`` may be given as ``bytes`` (fast); a received one is ``bytes`` too (see :meth:`deserialize`)."""

    header: Header = field(default_factory=Header)
    height: uint32 = 0
    width: uint32 = 0
    encoding: str = ""
    is_bigendian: uint8 = 0
    step: uint32 = 0
    data: sequence[uint8] = field(default_factory=list)

    @classmethod
    def deserialize(cls, data: bytes, has_header: bool = True, use_version_2: bool | None = None) -> "Image":
        """Decodes CDR bytes with rosbags, whose pixel buffer is one NumPy view, not Cyclone's list of ints (a
        160x120 colour frame: ~0.07 instead of ~0.4 ms). Readers call this for every sample."""
        if not has_header or use_version_2:
            return super().deserialize(data, has_header=has_header, use_version_2=use_version_2)
        m = _typestore().deserialize_cdr(bytes(data), "sensor_msgs/msg/Image")
        stamp = Time(sec=m.header.stamp.sec, nanosec=m.header.stamp.nanosec)
        return cls(header=Header(stamp=stamp, frame_id=m.header.frame_id), height=m.height, width=m.width,
                   encoding=m.encoding, is_bigendian=m.is_bigendian, step=m.step, data=m.data.tobytes())


@final
@dataclass
class BatteryState(IdlStruct, typename="sensor_msgs::msg::dds_::BatteryState_"):
    header: Header = field(default_factory=Header)
    voltage: float32 = float("nan")
    temperature: float32 = float("nan")
    current: float32 = float("nan")
    charge: float32 = float("nan")
    capacity: float32 = float("nan")
    design_capacity: float32 = float("nan")
    percentage: float32 = float("nan")
    power_supply_status: uint8 = 0
    power_supply_health: uint8 = 0
    power_supply_technology: uint8 = 0
    present: bool = True
    cell_voltage: sequence[float32] = field(default_factory=list)
    cell_temperature: sequence[float32] = field(default_factory=list)
    location: str = ""
    serial_number: str = ""


@final
@dataclass
class Clock(IdlStruct, typename="rosgraph_msgs::msg::dds_::Clock_"):
    clock: Time = field(default_factory=Time)


ALL_TYPES = (Time, Header, String, Clock, Vector3, Point, Quaternion, Pose, PoseStamped, PoseWithCovariance, Twist,
             TwistStamped, TwistWithCovariance, Transform, TransformStamped, TFMessage, Odometry, Path, Image,
             BatteryState)
"""Every message struct of this module (the tests check each against rosbags' layout)."""
