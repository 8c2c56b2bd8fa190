<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>transelevator_ros</name>
  <version>0.1.0</version>
  <description>
    Emulator of a transelevator (stacker crane) after Rubio et al., Neural Comput and Applic
    24:277-285 (2014): the 9-state motor-actuator-structure model with end stops as a ROS 2
    node (voltages in, potentiometer voltages out), a validator computing the paper's RMSE
    (eq. 52), an offline simulator and a stability analysis.
  </description>
  <maintainer email="dev@transelevator.local">transelevator_ros developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <!-- launch/sim.launch.py and launch/validate.launch.py (full ROS 2 install only) -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>robot_state_publisher</exec_depend>
  <exec_depend>rviz2</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- validator bags: rosbags from PyPI through its rosdep key -->
  <exec_depend>python3-rosbags-pip</exec_depend>
  <!-- The validator writes its bags with the Python package mcap (PyPI: mcap), which has no
       rosdep key: install it with `pip install mcap` (requirements/runtime.txt pins it);
       without it validator_node stops at start naming it (or run it with write_bag:=false). -->
  <!-- `transelevator simulate` writes CSV and Parquet with polars (PyPI: polars), which has no
       rosdep key either: `pip install polars` (requirements/runtime.txt pins it); without it
       CSV falls back to numpy's writer and Parquet is refused with a message naming polars. -->
  <!-- The model core runs long runs with a kernel compiled by numba (PyPI: numba). Its rosdep
       key python3-numba resolves on Debian and on Ubuntu bionic and focal only, not on noble
       (Jazzy's Ubuntu), so it is not declared here: `pip install numba` (requirements/runtime.txt
       pins it); without it the core runs its numpy path, the same states to rounding, slower
       where events are frequent (docs/model.md). -->

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>python3-psutil</test_depend>
  <test_depend>python3-mpmath</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
