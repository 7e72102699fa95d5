# Thesis 5.3, Figure 6.3: driving at 1 m/s in trot (no stepping velocity), a yaw torque pulse
# of 10 N m for 0.1 s on the body. The body turns over its wheels, the front and hind legs bend
# sideways (Eq. 5.35), and the assistant steps them back under their shoulders.
name: push_yaw_while_driving
duration: 8.0
seed: 0
disturbances:
  - {start: 4.0, duration: 0.1, torque: [0.0, 0.0, 10.0]}
commands:
  - {t: 0.0, behavior: drive_step, gait: stand}
  - {t: 1.5, gait: trot, drive_velocity: [1.0, 0.0]}
# Measured (issue #11): 7 corrective steps, cross-track error at most 0.026 m, 0.018 m from 2 s
# after the pulse.
expect:
  fell: false
  min_swings: 2
  max_track_error_m: 0.15
  max_recovered_track_error_m: 0.05   # back on the commanded path within 2 s of the pulse
  max_faults: 0
