<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>contour_net</name>
  <version>0.1.0</version>
  <description>
    Contour-Net for an insect-like tactile antenna: a Hopf-oscillator CPG that switches from
    searching to contour sampling on contact, a shape classifier on the contact samples, and a
    PyBullet antenna simulator with the same topics as a hardware driver.
  </description>
  <maintainer email="dev@contour-net.local">contour_net developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-sklearn</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>dynamixel_sdk</exec_depend>
  <!-- Not in rosdep's base keys on every platform; installed from PyPI (requirements.txt). -->
  <exec_depend>python3-pybullet-pip</exec_depend>
  <exec_depend>python3-mcap-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
