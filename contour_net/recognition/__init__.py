"""What the antenna touched: scans of contacts, their features, the No-Prop-fast network with
calibration and novelty, the live recogniser that decides during a trace, the packaged models.
Runs on the robot: imports neither rclpy nor the simulator."""
