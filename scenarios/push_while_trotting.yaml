# A lateral push of 60 N for 0.1 s on the body while trotting in place.
name: push_while_trotting
duration: 5.0
seed: 0
disturbances:
  - {start: 3.0, duration: 0.1, force: [0.0, 60.0, 0.0]}
commands:
  - {t: 0.0, behavior: drive_step, gait: stand}
  - {t: 1.5, gait: trot}
# The gait itself is under test: the plain gait, without the driving assistant (5.3), which would
# keep the wheels on the ground while no stepping velocity is commanded.
controller: {assistant: {enabled: false}}
expect:
  fell: false
  max_faults: 0
