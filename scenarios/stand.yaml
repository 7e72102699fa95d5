# Stand up from the folded rest pose and hold the default pose (0.32 m) in place.
name: stand
duration: 3.0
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
