<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>tspfl_controller</name>
  <version>0.1.0</version>
  <description>
    Task spaces (y, J, J'q') and the task-space partial feedback
    linearization law (Shkolnik and Tedrake, Theorems 1 and 2) with PD on y;
    the controller node.
  </description>
  <maintainer email="tspfl-maintainers@example.org">tspfl maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>tspfl_msgs</exec_depend>
  <exec_depend>tspfl_sim</exec_depend>
  <exec_depend>pinocchio</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-numba</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
