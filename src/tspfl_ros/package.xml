<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>tspfl_ros</name>
  <version>0.1.0</version>
  <description>
    The ROS plumbing every tspfl node shares: QoS profiles, time stamps,
    the spin loop, the JointState CDR fast path, robot and node
    parameters, and the conversion between tspfl_msgs and the core's
    types.
  </description>
  <maintainer email="tspfl-maintainers@example.org">tspfl maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>tspfl_msgs</exec_depend>
  <exec_depend>tspfl_core</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
