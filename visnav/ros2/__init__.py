"""ROS 2 for visnav: the policy as a ROS 2 node, the simulator as a ROS 2 peer, episodes as MCAP.

It needs no ROS installation: Eclipse Cyclone DDS (``cyclonedds``) speaks ROS 2's conventions on the
wire (:mod:`visnav.ros2.dds`), so nodes on ``rmw_cyclonedds_cpp`` see its topics. Install with
``pip install 'visnav[ros2]'``. Modules: :mod:`~visnav.ros2.messages` (the message types),
:mod:`~visnav.ros2.convert` (messages ↔ arrays), :mod:`~visnav.ros2.drive` (``visnav ros2 drive``),
:mod:`~visnav.ros2.sim_peer` (``visnav ros2 sim``), :mod:`~visnav.ros2.episode` (frames and MCAP files).
"""
