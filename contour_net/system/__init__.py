"""Running a whole system: system files, the supervisor and its children, ROS domains, the demo."""
