"""Names the nodes agree on over DDS (README "Interfaces"); plain strings, no rclpy.

``joint_states`` and ``wheel_torque`` are sensor_msgs/JointState with one
entry per wheel, :data:`WHEEL_JOINTS`, matched by name (the order in a
message is free). ``state`` and ``sim/state`` are JointState too, with the
two generalized coordinates :data:`STATE_JOINTS`: position [φ, θ] [rad],
velocity [φ̇, θ̇] [rad/s] (:mod:`balbot_model.dynamics` for the signs).
"""

WHEEL_JOINTS = ('left_wheel_joint', 'right_wheel_joint')
STATE_JOINTS = ('wheel', 'pitch')
