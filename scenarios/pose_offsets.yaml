# The pose offsets of Figure 4.2 while standing, each held 2 s then released: roll, pitch, yaw,
# height; each must be tracked within 2 degrees or 1 cm (metrics pose_tracking).
name: pose_offsets
duration: 11.0
seed: 0
commands:
  - {t: 0.0, behavior: drive_step, gait: stand}
  - {t: 1.5, pose_offset: {rpy: [0.2, 0.0, 0.0]}}
  - {t: 3.5, pose_offset: {rpy: [0.0, 0.2, 0.0]}}
  - {t: 5.5, pose_offset: {rpy: [0.0, 0.0, 0.3]}}
  - {t: 7.5, pose_offset: {rpy: [0.0, 0.0, 0.0], height: -0.05}}
  - {t: 9.5, pose_offset: {height: 0.0}}
expect:
  fell: false
  max_pose_angle_error_deg: 2.0
  max_pose_height_error_m: 0.01
  max_faults: 0
