<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>scan_nodes</name>
  <version>0.1.0</version>
  <description>Nodes of the two-mirror lidar scanner simulation (demand generator, time-optimal controller, stick-slip plant, scan geometry, MCAP recorder) and their ROS-free control core.</description>
  <maintainer email="scanner@example.com">scanner maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- Every module the executables and ./scanner's command line import (tests/test_package_xml.py
       walks their imports and holds this list to them). -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>scan_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-numba</exec_depend>  <!-- the controller's and plant's kernels; brings llvmlite -->
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-ruamel.yaml</exec_depend>  <!-- bag metadata.yaml, as rosbags writes it -->
  <exec_depend>python3-lz4</exec_depend>  <!-- lz4 chunk compression of bags -->
  <exec_depend>python3-matplotlib</exec_depend>  <!-- analysis plots -->
  <exec_depend>python3-pytest</exec_depend>  <!-- ./scanner test, and the scan_nodes.testing plugin -->
  <!-- pip-only: no rosdep key for these; install them with pip at the versions of requirements.lock:
       rosbags (bags: writer, reader, typestore), mcap and mcap-ros2-support (bag checks, second decoder),
       zstandard (zstd chunk compression), foxglove-sdk (the live Foxglove view of sim and replay),
       dask and distributed (./scanner study), pyarrow (study results). -->

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
