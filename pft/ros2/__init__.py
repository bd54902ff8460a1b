"""ROS 2 on the wire: pft's values as ROS 2 messages over Zenoh, the way rmw_zenoh sends them.

- :mod:`pft.ros2.messages`: the ``rosbags`` type store of ROS 2 Jazzy, CDR ``encode`` /
  ``decode``, and the converters between pft's values and ROS 2 messages;
- :mod:`pft.ros2.wire`: rmw_zenoh's key expressions, liveliness tokens, attachments, QoS
  strings and GIDs, with :class:`pft.ros2.wire.Ros2Publisher` and
  :class:`pft.ros2.wire.Ros2Subscriber` over a Zenoh session;
- :mod:`pft.ros2.topics`: the topics pft's services use and the ``--ros2`` flags.

``docs/ros2.md`` says which topics each service sends and reads.
"""
