<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS defaults for the andor_planner node's process (andor_planner/ros/dds_profiles.py).
  planner_node points FASTRTPS_DEFAULT_PROFILES_FILE here unless it is set already (then
  yours is used as it is, and these are not). Timing and resource limits only: the QoS
  policies (history, depth, reliability, durability, liveliness) come from the node.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <!--
    heartbeatPeriod: a reliable writer asks its subscribers for acknowledgements every
    HEARTBEAT_PERIOD (andor_planner/ros/interface.py) instead of every 3 s. The node never has more than ANSWER_WINDOW answers on
    ~/events unacknowledged (andor_planner/ros/interface.py, answers.py); with 3 s it waited
    up to 3 s for acknowledgements from subscribers that had everything long ago.
  -->
  <data_writer profile_name="andor_planner_node_writers" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>10000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
  <!--
    resourceLimitsQos: the node's keep-all report subscriptions hold as many reports it has
    not taken yet as its report queue: REPORT_QUEUE_DEPTH in andor_planner/ros/interface.py
    (Fast DDS's default: 5000). test/package/test_docs.py and test/ros/test_dds_profiles.py
    check both values below against that constant. Beyond that a reader stops
    acknowledging, and the reporter resends only at its own writer's next heartbeat
    (3 s by default): a burst faster than the executor takes it then crawls.
  -->
  <data_reader profile_name="andor_planner_node_readers" is_default_profile="true">
    <topic>
      <resourceLimitsQos>
        <max_samples>10000</max_samples>
        <max_samples_per_instance>10000</max_samples_per_instance>
      </resourceLimitsQos>
    </topic>
  </data_reader>
</profiles>
