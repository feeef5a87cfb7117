<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>tspfl_bringup</name>
  <version>0.1.0</version>
  <description>
    Parameter files for every tspfl robot (installed to
    share/tspfl_bringup/config) and the one-command bringup that starts
    the simulator, planner, controller and recorder as processes and
    summarizes the run.
  </description>
  <maintainer email="tspfl-maintainers@example.org">tspfl maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>tspfl_msgs</exec_depend>
  <exec_depend>tspfl_sim</exec_depend>
  <exec_depend>tspfl_controller</exec_depend>
  <exec_depend>tspfl_planner</exec_depend>
  <exec_depend>tspfl_core</exec_depend>
  <exec_depend>tspfl_ros</exec_depend>
  <exec_depend>tspfl_recording</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- the recorder: the types it records, and its MCAP writer;
       mcap and mcap-ros2-support come from pip (docs/getting_started.md) -->
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>python3-zstandard</exec_depend>
  <!-- the review command: figures and the GIF -->
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-pil</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
