"""contour_net: Contour-Net tactile contour tracing and shape recognition for a robot antenna.

Its rooms are its layers, bottom first (docs/ARCHITECTURE.md; test/test_layers.py keeps
imports pointing down): model/, recognition/ and hardware/ (the ROS-free core, also on the
robot), the worlds in the top-level sim_bridge package, experiments/ (the offline engine),
nodes/ (the rclpy shells), and the tools: system/, bag/, cli/. See README.md.
"""

__version__ = '0.1.0'
