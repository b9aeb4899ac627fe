<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>btsmc_ros</name>
  <version>0.1.0</version>
  <description>
    Trajectory tracking for wheeled (unicycle) robots under unknown disturbances: a learning
    observer estimates the disturbance and a sliding mode controller with an adaptive
    barrier-function gain keeps the tracking error inside a set band.
  </description>
  <maintainer email="maintainers@btsmc-ros.invalid">btsmc_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- Also needed, from pip (no rosdep keys for them): mcap and rosbags (recorder, replay,
       btsmc-report, btsmc-bag), foxglove-sdk (viewer). README, "Building with colcon":
       pip install mcap rosbags foxglove-sdk; the tests also websockets and evo -->

  <test_depend>ament_flake8</test_depend>
  <test_depend>lifecycle_msgs</test_depend>
  <test_depend>test_msgs</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
