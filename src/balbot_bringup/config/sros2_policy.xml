<?xml version="1.0" encoding="UTF-8"?>
<!--
  SROS2 access-control policy for the robot graph (docs/reliability.md, "Security"): one enclave per node, and
  only the controller (lqr_node, or mpc_node in its place) may publish wheel_torque. Format: ROS 2 design article 181 ("ROS 2 Access Control
  Policies", policy version 0.2.0). The common node profile (parameter services, rosout, type
  descriptions) is included from sros2's own templates, as the sros2 examples do.

  NOT VERIFIED HERE: the pip wheels' Fast DDS has no security plugins and sros2 is not packaged,
  so this file has only been checked to be well-formed XML. Generate the permissions with
      ros2 security generate_artifacts -k ~/balbot_keystore -p sros2_policy.xml
-->
<policy version="0.2.0" xmlns:xi="http://www.w3.org/2001/XInclude">
  <enclaves>
    <enclave path="/balbot/imu_node">
      <profiles>
        <profile ns="/" node="imu_node">
          <xi:include href="/opt/ros/jazzy/share/sros2/policy/common/node.xml" xpointer="xpointer(/profile/*)"/>
          <topics publish="ALLOW">
            <topic>imu/data_raw</topic>
            <topic>diagnostics</topic>
          </topics>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/balbot/encoder_node">
      <profiles>
        <profile ns="/" node="encoder_node">
          <xi:include href="/opt/ros/jazzy/share/sros2/policy/common/node.xml" xpointer="xpointer(/profile/*)"/>
          <topics publish="ALLOW">
            <topic>joint_states</topic>
            <topic>diagnostics</topic>
          </topics>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/balbot/kalman_node">
      <profiles>
        <profile ns="/" node="kalman_node">
          <xi:include href="/opt/ros/jazzy/share/sros2/policy/common/node.xml" xpointer="xpointer(/profile/*)"/>
          <topics subscribe="ALLOW">
            <topic>imu/data_raw</topic>
            <topic>joint_states</topic>
          </topics>
          <topics publish="ALLOW">
            <topic>state</topic>
            <topic>imu/data</topic>
            <topic>diagnostics</topic>
          </topics>
          <services reply="ALLOW">
            <service>reset</service>
          </services>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/balbot/lqr_node">
      <profiles>
        <profile ns="/" node="lqr_node">
          <xi:include href="/opt/ros/jazzy/share/sros2/policy/common/node.xml" xpointer="xpointer(/profile/*)"/>
          <topics subscribe="ALLOW">
            <topic>state</topic>
          </topics>
          <topics publish="ALLOW">
            <topic>wheel_torque</topic>
            <topic>excitation</topic>
            <topic>diagnostics</topic>
          </topics>
          <services reply="ALLOW">
            <service>enable</service>
            <service>excite</service>
          </services>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/balbot/mpc_node">
      <profiles>
        <profile ns="/" node="mpc_node">
          <xi:include href="/opt/ros/jazzy/share/sros2/policy/common/node.xml" xpointer="xpointer(/profile/*)"/>
          <topics subscribe="ALLOW">
            <topic>state</topic>
          </topics>
          <topics publish="ALLOW">
            <topic>wheel_torque</topic>
            <topic>excitation</topic>
            <topic>diagnostics</topic>
          </topics>
          <services reply="ALLOW">
            <service>enable</service>
            <service>excite</service>
          </services>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/balbot/qik_node">
      <profiles>
        <profile ns="/" node="qik_node">
          <xi:include href="/opt/ros/jazzy/share/sros2/policy/common/node.xml" xpointer="xpointer(/profile/*)"/>
          <topics subscribe="ALLOW">
            <topic>wheel_torque</topic>
            <topic>joint_states</topic>
            <topic>state</topic>
          </topics>
          <topics publish="ALLOW">
            <topic>diagnostics</topic>
          </topics>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/balbot/operator">
      <profiles>
        <profile ns="/" node="operator">
          <xi:include href="/opt/ros/jazzy/share/sros2/policy/common/node.xml" xpointer="xpointer(/profile/*)"/>
          <topics subscribe="ALLOW">
            <topic>diagnostics</topic>
            <topic>state</topic>
          </topics>
          <services request="ALLOW">
            <service>enable</service>
            <service>reset</service>
          </services>
        </profile>
      </profiles>
    </enclave>
  </enclaves>
</policy>
