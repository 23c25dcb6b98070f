<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS over UDPv4 alone, no shared memory: bench_join.py's comparison (bench/README.md,
     "A reader joining the loop"). rmw_fastrtps applies it only with ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET;
     under LOCALHOST, the project's default, it keeps shared memory. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>udp_only</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="udp_only_participant" is_default_profile="true">
    <rtps>
      <userTransports><transport_id>udp_only</transport_id></userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
