"""Drivers for a real antenna's hardware (Dynamixel X-series servos), with no simulator underneath."""
