"""The ports a robot offers, simulated (diagrams/simulation.py) or real (RobotHardware).

The controller diagram connects to exactly these, so it runs unchanged on either; the
port-parity test checks both sides against this table. Per-leg arrays are leg-major in
the order FR, FL, HR, HL; joints per leg are abad, hip, knee (+ wheel for commands).
"""

from __future__ import annotations

# Sensor outputs: name -> size.
ROBOT_OUTPUTS: dict[str, int] = {
    "imu_orientation": 4,  # quaternion (w, x, y, z) of B in G
    "imu_angular_velocity": 3,  # rad/s, in B
    "imu_linear_acceleration": 3,  # m/s^2, specific force in B (reads +g upwards at rest)
    "leg_joint_position": 12,  # rad, joint encoders
    "leg_joint_velocity": 12,  # rad/s
    "wheel_position": 4,  # rad, Hall encoders (quantised)
    "wheel_velocity": 4,  # rad/s, from Hall counts
}

# Command inputs: name -> size. 16 joints = 4 legs x (abad, hip, knee, wheel).
ROBOT_INPUTS: dict[str, int] = {
    "joint_desired_state": 32,  # desired positions (16) then desired velocities (16)
    "joint_feedforward_torque": 16,  # N m, added to the joint PD of the motor drivers
}

N_JOINTS = 16

# The planned contacts every controller publishes for the estimator (Eq. 4.8/4.9): s_phi per leg
# (1 contact, 0 swing), then the phase through its sub-phase (negative: no phase, P(c) = s_phi).
CONTACT_SCHEDULE_SIZE = 8
