# Thesis 5.3, Figure 6.5: driving at 0.5 m/s in trot (no stepping velocity) into a 6 cm step in
# front of the front-right wheel only (taller than the 5 cm wheel radius: it cannot roll up).
# Its utility drops, it swings higher and longer, gets onto the step and the robot carries on
# (the hind-right wheel, in the same track, meets the step 0.4 s later and does the same).
name: stuck_wheel
duration: 9.0
seed: 0
terrain:
  obstacles:
    - {center: [1.0, -0.115, 0.03], size: [0.4, 0.12, 0.06]}
commands:
  - {t: 0.0, behavior: drive_step, gait: stand}
  - {t: 1.5, gait: trot, drive_velocity: [0.5, 0.0]}
expect:
  fell: false
  min_distance_m: 3.3           # the step ends at x = 1.2 m: the robot carries on well past it
  min_obstacle_contact_s: 0.1   # the wheels really met the step
  max_min_utility_fr: 0.5       # the stuck leg's utility drops (Eq. 5.36) ...
  min_swing_height_fr_m: 0.06   # ... it swings as high as the 6 cm step (Eq. 5.38) ...
  min_swings_fr: 2              # ... onto it and off it again
  min_swings: 2
  max_tilt_deg: 20.0
  max_faults: 0
