<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS defaults of every hyd-rig process (hyd_msgs_util.node_main.middleware_defaults sets
  FASTRTPS_DEFAULT_PROFILES_FILE to this file unless the operator set it to a file of their own).

  Why: a reliable reader hands samples over in order, so one datagram lost on a network holds
  back every later sample of that writer until the writer repairs it : and Fast DDS's writer
  asks its readers what they miss only on its periodic heartbeat, every 3 s by default. Across
  two machines with 1 % of the datagrams lost (test_multi_host.py) the reference points (sent
  0.2 s ahead) then came seconds late: the controller answered 0 V for want of them (1321 of
  4000 samples of poly-10mm-2s) and the rig missed the reference by 8 mm. On one machine the
  loopback and shared memory lose nothing and the heartbeat never mattered.

  A heartbeat every 50 ms bounds a repair at about 60 ms (heartbeat, the reader's ACKNACK, the
  resend): well inside the reference's 0.2 s lead; the loop's own 1 kHz topics are best effort
  and never wait for one. Its cost: one small message per reliable writer and matched reader per
  period, in Fast DDS's own threads; at 10 ms that cost showed on the loop's core (more samples
  left unanswered, across the link: 945 of 12153 against 140 without the profile, one run each),
  at 50 ms the lossy link tracked within 10.8-20.2 um (test_multi_host.py, two runs).
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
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
