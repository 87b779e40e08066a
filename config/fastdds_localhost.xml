<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS profile of every hyd-rig process on one machine (discovery range LOCALHOST, the
  default): hyd_msgs_util.node_main.default_discovery_to_localhost selects it unless the operator
  set FASTRTPS_DEFAULT_PROFILES_FILE, and hands the range to rmw as SYSTEM_DEFAULT so that this
  profile, not rmw's own LOCALHOST set-up, configures the participant. It keeps what LOCALHOST
  means: peers only at 127.0.0.1, no multicast announcement, so nothing on the lab network sees
  the graph, and differs in one thing: UDP on the loopback only, no shared memory.

  Why: rmw_fastrtps's LOCALHOST set-up always adds Fast DDS's shared-memory transport, and opening
  the shared-memory port of a newly discovered reader runs a health check that sleeps a third of
  healthy_check_timeout_ms (333 ms by default) whenever the reader's listener has not yet counted a
  wake-up, in a Fast DDS thread that holds a lock the writer's publish needs (strace of the
  simulator: the discovery thread in clock_nanosleep(0.333 s) just after opening
  /dev/shm/fastrtps_portNNNN; the main thread in futex_wait inside rclpy's publish for the same
  0.333 s). So a reader joining the running graph, a restarted controller, a Modbus bridge, a
  colleague's `ros2 topic echo /hyd/sample`, could stall the loop's sample for a third of a
  second and trip the selector's 50 ms watchdog (Fast-DDS issue #6535; seen in CI as "no sample
  for 333 ms" and "Modbus connection lost"). Over UDP no port is opened that way. A stock ROS 2
  process on LOCALHOST (shared memory and UDP) still talks to these over UDP.

  The writers' heartbeat: as in fastdds_profiles.xml (the profile of the other ranges), and
  test_fault_isolation.py checks the two say the same.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>hyd_rig_loopback_udp</transport_id>
        <type>UDPv4</type>
        <!-- as rmw's LOCALHOST set-up: the participants on one host it looks for -->
        <maxInitialPeersRange>32</maxInitialPeersRange>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="hyd_rig_localhost_participant" is_default_profile="true">
      <rtps>
        <builtin>
          <!-- a unicast locator and no multicast one: no announcement on the segment -->
          <metatrafficUnicastLocatorList>
            <locator>
              <udpv4>
                <address>127.0.0.1</address>
              </udpv4>
            </locator>
          </metatrafficUnicastLocatorList>
          <initialPeersList>
            <locator>
              <udpv4>
                <address>127.0.0.1</address>
              </udpv4>
            </locator>
          </initialPeersList>
        </builtin>
        <userTransports>
          <transport_id>hyd_rig_loopback_udp</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
    <data_writer profile_name="hyd_rig_writer" is_default_profile="true">
      <times>
        <heartbeatPeriod>
          <sec>0</sec>
          <nanosec>50000000</nanosec>
        </heartbeatPeriod>
      </times>
    </data_writer>
  </profiles>
</dds>
