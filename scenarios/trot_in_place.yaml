# Trot in place (no driving, no stepping velocity) after the stand-up.
name: trot_in_place
duration: 5.0
seed: 0
commands:
  - {t: 0.0, behavior: drive_step, gait: stand}
  - {t: 1.5, gait: trot}
# The gait itself is under test: the plain gait, without the driving assistant (5.3), which would
# keep the wheels on the ground while no stepping velocity is commanded.
controller: {assistant: {enabled: false}}
expect:
  fell: false
  max_distance_m: 0.3
  max_faults: 0
