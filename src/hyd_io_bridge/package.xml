<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hyd_io_bridge</name>
  <version>0.1.0</version>
  <description>hyd-rig hardware side: the five-mode valve selector with manual override and all-stop, and the I/O bridge to a real rig.</description>
  <maintainer email="maintainers@hyd-rig.org">hyd-rig maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>hyd_msgs_util</exec_depend>
  <exec_depend>hyd_plant_sim</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- the control desk: its web server; its plotting library uPlot comes from npm at build time
       (package.json here: `npm ci`, then setup.py copies it into the package) -->
  <exec_depend>python3-aiohttp</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <build_depend>npm</build_depend>

  <test_depend>python3-pytest</test_depend>
  <!-- the Modbus reference the tests hold modbus_tcp.py's client and server against -->
  <test_depend>python3-pymodbus</test_depend>
  <!-- the desk's browser tests: selenium driving Debian's chromium + chromium-driver -->
  <test_depend>python3-selenium</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
