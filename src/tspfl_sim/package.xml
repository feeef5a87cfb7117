<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>tspfl_sim</name>
  <version>0.1.0</version>
  <description>
    The simulator node: steps the core plant (tspfl_core) in lockstep with
    the controller or in real time, and publishes its joint states, clock
    and markers.
  </description>
  <maintainer email="tspfl-maintainers@example.org">tspfl maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>tspfl_core</exec_depend>
  <exec_depend>tspfl_ros</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>tspfl_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>pinocchio</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-numba</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
