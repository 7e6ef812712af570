"""Recordings in and out: moves bytes and arrays, nothing else.

- ``layouts``: the closed set of layouts (:class:`~afford_logs.io.layouts.Layout`), their topic
  rules and detection; ``containers``: bags, rosbag2 folders, .db3/.mcap behind one API;
  ``bags``: :class:`~afford_logs.io.bags.Recording`, a stream of DepthFrame and its ``info()``.
- ``ros``: type stores, ROS 1 -> ROS 2 conversion; ``ros_msgs``: stamps, headers, images,
  CameraInfo and tf for both stores, and their readers; ``images``, ``pointcloud2``: messages
  <-> numpy; ``camera``: RealSense SDK strings and extrinsics; ``messages``: what is carried.
- ``writers``: recordings in every layout; ``mcap_out`` / ``mcap_in``: the MCAP afford-logs
  writes and reads back; ``afford_msgs``: its own channels; ``rosbags_shim``: rosbags' private
  names, in one place.
"""
