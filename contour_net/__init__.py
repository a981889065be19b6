"""contour_net: Contour-Net tactile contour tracing and shape recognition for a robot antenna.

The core (hopf, controller, params, tracing, robustness) is free of ROS; ROS node shells
live in contour_net.nodes. See README.md.
"""

__version__ = '0.1.0'
