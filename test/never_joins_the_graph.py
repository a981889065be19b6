#!/usr/bin/env python3
"""A process that runs but never becomes a ROS node (the supervisor's readiness test)."""
import time

while True:
    time.sleep(1)
