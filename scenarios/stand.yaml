# Stand up from the folded rest pose, hand over to the locomotion controller (MPC + WBIC) and
# stand still at the default pose (0.32 m) for 5 s.
name: stand
duration: 6.0
seed: 0
commands:
  - {t: 0.0, behavior: drive_step, gait: stand}
expect:
  fell: false
  max_distance_m: 0.05
  min_final_base_height_m: 0.30
  max_final_base_height_m: 0.34
  max_tilt_deg: 3.0
  max_faults: 0
