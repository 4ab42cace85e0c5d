<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>manip_dynamics</name>
  <version>0.1.0</version>
  <description>
    A ROS 2 node that gives a robot arm's kinematics and dynamics from its URDF and joint_states:
    tip pose and twist, Jacobians in base and tool axes, differential motion between frames
    (R. Paul), and inverse-dynamics torques.
  </description>
  <maintainer email="maintainers@users.noreply.manipdynamics.example">manip_dynamics maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <!-- package:// URIs of robot_description_file are resolved through the ament index -->
  <exec_depend>ament_index_python</exec_depend>
  <!-- robot_description_file ending in .xacro is expanded with xacro's Python API -->
  <exec_depend>xacro</exec_depend>
  <exec_depend>manip_dynamics_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <!-- the per-call kernels (the package manip_dynamics/kernels/) are compiled with numba -->
  <exec_depend>python3-numba</exec_depend>
  <!-- yourdfpy has no rosdep key: install it with pip (see README.md) -->
  <exec_depend>yourdfpy</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
