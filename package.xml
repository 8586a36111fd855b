<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>andor_planner</name>
  <version>0.1.0</version>
  <description>
    Hierarchical AND/OR graph task planner for human-robot collaboration: loads task graphs
    from text files, tracks what has been done, and publishes what can be done next, by whom
    and at what cost.
  </description>
  <maintainer email="maintainers@andor-planner.example.org">andor_planner maintainers</maintainer>
  <license>MIT</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-rich</exec_depend>
  <!-- The dashboard: its web server, and Graphviz for the picture (optional: without it
       the page shows a structured view). -->
  <exec_depend>python3-aiohttp</exec_depend>
  <exec_depend>graphviz</exec_depend>

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>python3-selenium</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
