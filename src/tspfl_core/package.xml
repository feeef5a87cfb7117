<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>tspfl_core</name>
  <version>0.1.0</version>
  <description>
    The ROS-free core of tspfl: the N-link pendulum model (Pinocchio), its
    closed-form and compiled dynamics, the plant integrator, task spaces,
    the task-space PFL law and tracking, goal levels, balancing (LQR) and
    swing-up metrics. Imported by the simulator, the planner and the
    controller; no rclpy.
  </description>
  <maintainer email="tspfl-maintainers@example.org">tspfl maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>pinocchio</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-numba</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
