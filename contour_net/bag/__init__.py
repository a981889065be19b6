"""MCAP bags in the rosbag2 layout: record, play, info, recover (``contour-net bag``).

format, writer, reader, recovery and msgdefs are ROS-free (the mcap library and the .msg files of the ament index);
record and play are the rclpy parts.
"""
