<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS for a process that observes a balancing loop (op; a topic echo or a recorder started by hand):
     UDP on the loopback interface only, no shared memory. The loop's writers then never open a
     shared-memory port for its readers, which waits, inside their publish, for the new reader's listener:
     up to healthy_check_timeout_ms / 3 = 333 ms (docs/reliability.md, "Observers beside the loop").
     rmw_fastrtps applies a profile's transports only with ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET (under
     LOCALHOST it sets up shared memory and loopback UDP itself); the interface whitelist keeps the
     traffic on this machine all the same. Use:
       ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET FASTRTPS_DEFAULT_PROFILES_FILE=<this file> ros2 topic echo state -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>loopback_udp</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="balbot_observer" is_default_profile="true">
    <rtps>
      <userTransports><transport_id>loopback_udp</transport_id></userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
