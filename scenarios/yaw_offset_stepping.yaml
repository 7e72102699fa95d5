# Step forward at 0.3 m/s facing 0.3 rad to the left (yaw pose offset): the robot walks along x
# while its body points elsewhere (chapter 6, Figure 6.1).
name: yaw_offset_stepping
duration: 7.0
seed: 0
commands:
  - {t: 0.0, behavior: drive_step, gait: stand}
  - {t: 1.5, gait: trot, pose_offset: {rpy: [0.0, 0.0, 0.3]}}
  - {t: 2.5, step_velocity: [0.3, 0.0]}
expect:
  fell: false
  min_final_yaw_rad: 0.2
  max_final_yaw_rad: 0.4
  min_distance_m: 1.0
  max_final_abs_y_m: 0.3
  max_faults: 0
