<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS defaults for gra-sil processes (set through FASTRTPS_DEFAULT_PROFILES_FILE by
  gra_ros.env.isolated_env, unless the user names a profile file of their own).

  Reliable writers announce what they hold with a periodic heartbeat, and readers acknowledge
  on it. Fast DDS's default period is 3 s, so a node that waits at the end of a run until the
  recorder has acknowledged its last samples (Publisher.wait_for_all_acked) waited about 3 s
  every run. 50 ms keeps that wait short at a cost of a few small messages per second per writer.

  Participants announce themselves every 250 ms instead of every 3 s. With the default, the
  start barrier of most runs (six processes starting at once on two busy cores) waited about
  2.5-3 s after every node was built, as if one pair only met at the next periodic
  announcement; with 250 ms that wait is gone (measured, see README "Speed").

  ROS QoS (history, reliability, durability) is still set by rmw_fastrtps from the code.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="gra_sil_default_participant" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <leaseAnnouncement>
            <sec>0</sec>
            <nanosec>250000000</nanosec>
          </leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
  <data_writer profile_name="gra_sil_default_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>50000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
