"""A real antenna's hardware, with no ROS and no simulator underneath: the Dynamixel X-series
servo bus and contact sensing from the servos' readings (the driver's node is in nodes/)."""
