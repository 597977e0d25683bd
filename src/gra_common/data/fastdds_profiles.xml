<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS defaults for gra-sil processes (set through FASTRTPS_DEFAULT_PROFILES_FILE by
  gra_common.ros_env.isolated_env, unless the user names a profile file of their own).

  Reliable writers announce what they hold with a periodic heartbeat, and readers acknowledge
  on it. Fast DDS's default period is 3 s, so a node that waits at the end of a run until the
  recorder has acknowledged its last samples (Publisher.wait_for_all_acked) waited about 3 s
  every run. 50 ms keeps that wait short at a cost of a few small messages per second per writer.
  ROS QoS (history, reliability, durability) is still set by rmw_fastrtps from the code.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="gra_sil_default_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>50000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
