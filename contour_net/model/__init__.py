"""The model of the paper, free of ROS and of the simulator: the Hopf CPG, the Contour-Net
controller and its parameters, the antenna's kinematics and actuation, the object classes."""
