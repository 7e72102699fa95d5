# Issue #12: driving at 1.5 m/s onto a platform 8 cm higher, nothing commanded: the JumpTrigger
# sees the step in the terrain profile (no end within range), jumps onto it and drives on.
name: jump_onto_step
duration: 4.5
seed: 0
terrain:
  obstacles:
    - {center: [3.6, 0.0, 0.04], size: [2.0, 1.5, 0.08]}
controller: {jump: {trigger: true}}
commands:
  - {t: 0.0, behavior: drive_step, gait: stand}
  - {t: 1.4, drive_velocity: [1.5, 0.0]}
expect:
  fell: false
  min_jump_count: 1
  max_jump_count: 1
  max_landing_tilt_deg: 20.0
  min_speed_retained: 0.8
  min_final_base_height_m: 0.35   # on the platform (0.08 m) at the driving height
  min_distance_m: 3.5
