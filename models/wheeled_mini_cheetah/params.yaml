# What the controller needs that the URDF cannot say. Masses, inertias, link lengths,
# hip positions and the tire (a_end, b_end: its collision mesh) are read from
# wheeled_mini_cheetah.urdf, never copied here.
urdf: wheeled_mini_cheetah.urdf
# The plant's URDF per tire collision geometry (scenario `plant.tire_collision`, hardware
# `virtual.plant.tire_collision`); generate.py writes both, identical but for the tires' collision
# elements. The controller always reads `urdf` (the tire's a_end, b_end are the same in both).
tire_collisions: {hull: wheeled_mini_cheetah.urdf, spheroid: wheeled_mini_cheetah_spheroid.urdf}
scene: scene.dmd.yaml
base_link: body
leg_order: [FR, FL, HR, HL]            # thesis figures; also the order of every per-leg array
joint_suffixes: [abad, hip, knee, wheel]  # joint "<leg>_<suffix>", q1..q4 of Figure 4.3
# Sign of each URDF joint (abad, hip, knee, wheel) against the angles of Figure 4.3 / Eq. 4.4.
# All +1: the URDF's axes (abad +x; hip, knee, wheel -y) were chosen so Eq. 4.4 holds as printed.
# The motors' own directions are per joint in hardware/<robot>.yaml.
joint_directions: [1, 1, 1, 1]
default_height: 0.32   # m, driving-stepping pose height (thesis 5, "for our robot, 32cm")
# Folded resting pose (abad, hip, knee) the robot starts in, lying on its wheels.
rest_pose: [0.0, -1.35, 2.7]
hall_pulses_per_rev: 84   # wheel Hall encoder (thesis 6)
imu_frame: body           # the IMU sits at the body origin, axes aligned with B
