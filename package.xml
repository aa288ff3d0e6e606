<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>bomp_ros</name>
  <version>0.1.0</version>
  <description>
    BOMP (bilevel optimal motion planning) for differential-drive robots and car-like vehicles:
    J2-function collision avoidance between convex polygons, MAKKT relaxation, pseudospectral
    collocation and IPOPT through CasADi, with an rclpy planner node and a headless pybullet
    TurtleBot3 simulator.
  </description>
  <maintainer email="dev@bomp-ros.invalid">bomp_ros developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-shapely</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- casadi and pybullet are not in rosdep's default keys; pip install them (see README). -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
