"""rclpy shells around the ROS-free core: parameters, topics, QoS and timers, nothing else."""
