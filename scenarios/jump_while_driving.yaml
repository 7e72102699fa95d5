# Thesis 5.1.2 "Hybrid Driving-Jumping" (Figure 6.4): driving at 1 m/s on flat ground, a jump of
# 0.15 m commanded by hand. The base must rise by at least 80 % of the command, land with the
# body tilted less than 20 degrees and drive on.
name: jump_while_driving
duration: 4.5
seed: 0
commands:
  - {t: 0.0, behavior: drive_step, gait: stand}
  - {t: 1.4, drive_velocity: [1.0, 0.0]}
  - {t: 2.4, behavior: jump, jump_height: 0.15}
expect:
  fell: false
  max_tilt_deg: 20.0
  min_distance_m: 2.2
  min_jump_count: 1
  max_jump_count: 1
  min_jump_rise_ratio: 0.8        # the base rises by >= 80 % of the commanded 0.15 m
  max_landing_tilt_deg: 20.0
  min_speed_retained: 0.8         # keeps driving
