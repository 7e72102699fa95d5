# Thesis 5.3: a slow turn while driving, yaw rate 0.3 rad/s at 0.5 m/s in trot (no stepping
# velocity). The stance wheels roll at the turn's differential speeds (assistant.turn_feedforward),
# the front and hind legs, which would have to slide sideways, bend and make short swings.
name: slow_turn
duration: 8.0
seed: 0
commands:
  - {t: 0.0, behavior: drive_step, gait: stand}
  - {t: 1.5, gait: trot, drive_velocity: [0.5, 0.0], yaw_rate: 0.3}
# Measured (issue #11): yaw-rate RMSE 0.093 rad/s, 50 swings, apex median 6 cm, at most 0.112 m.
# The yaw-rate RMSE is chaotic in this scenario: seeds 0-4 give 0.088-0.108 (compiled kernels,
# issue #10), and 1-16 ulp changes of the WBIC torques on the numpy code gave 0.081-0.113. The
# limit sits above that spread (0.1 failed on rounding alone); the plain trot gets 0.029.
expect:
  fell: false
  max_yaw_rate_rmse_radps: 0.12
  max_track_error_m: 0.1
  max_faults: 0
