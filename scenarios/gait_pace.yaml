# The pace gait for 5 s while driving at 0.5 m/s, with a lower dynamic character (gait_character
# 0.2: longer stance, thesis 5.1.3 "a lower d_g ... results in a more robust controlled gait"):
# the plain pace (0.5) rolls over within 3 s in this controller (measured, see the issue note).
name: gait_pace
duration: 6.5
seed: 0
commands:
  - {t: 0.0, behavior: drive_step, gait: stand}
  - {t: 1.5, gait: pace, gait_character: 0.2, drive_velocity: [0.5, 0.0]}
# The gait itself is under test: the plain gait, without the driving assistant (5.3), which would
# keep the wheels on the ground while no stepping velocity is commanded.
controller: {assistant: {enabled: false}}
expect:
  fell: false
  min_distance_m: 2.0
  max_faults: 0
