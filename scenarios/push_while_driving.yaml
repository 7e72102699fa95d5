# Thesis 5.3, Figure 6.3: driving at 1 m/s in trot (no stepping velocity), a lateral push of
# 60 N for 0.1 s. The legs bend sideways over wheels that cannot roll sideways (Eq. 5.35), their
# utilities drop, and the assistant lets them make corrective side steps (Eq. 5.23).
name: push_while_driving
duration: 8.0
seed: 0
disturbances:
  - {start: 4.0, duration: 0.1, force: [0.0, 60.0, 0.0]}
commands:
  - {t: 0.0, behavior: drive_step, gait: stand}
  - {t: 1.5, gait: trot, drive_velocity: [1.0, 0.0]}
# Measured (issue #11): 16 side steps, cross-track error at most 0.082 m and 0.034 m from 2 s
# after the push, tilt at most 12.5 deg.
expect:
  fell: false
  min_swings: 4                       # corrective side steps
  max_track_error_m: 0.15
  max_recovered_track_error_m: 0.15   # back within 0.15 m of the commanded path 2 s after the push
  max_tilt_deg: 20.0
  max_faults: 0
