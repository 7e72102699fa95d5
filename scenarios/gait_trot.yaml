# The trot gait for 5 s while driving at 0.5 m/s (gait table in hybrid_drake/planning/gaits.py).
name: gait_trot
duration: 6.5
seed: 0
commands:
  - {t: 0.0, behavior: drive_step, gait: stand}
  - {t: 1.5, gait: trot, drive_velocity: [0.5, 0.0]}
# The gait itself is under test: the plain gait, without the driving assistant (5.3), which would
# keep the wheels on the ground while no stepping velocity is commanded.
controller: {assistant: {enabled: false}}
expect:
  fell: false
  min_distance_m: 2.0
  max_faults: 0
