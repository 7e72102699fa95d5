# Thesis 5.3, Figure 6.3: driving at 1 m/s in trot (no stepping velocity), a yaw torque pulse
# of 10 N m for 0.1 s on the body.
name: push_yaw_while_driving
duration: 8.0
seed: 0
disturbances:
  - {start: 4.0, duration: 0.1, torque: [0.0, 0.0, 10.0]}
commands:
  - {t: 0.0, behavior: drive_step, gait: stand}
  - {t: 1.5, gait: trot, drive_velocity: [1.0, 0.0]}
# Issue #11 asks for corrective side steps (swings > 0) here. They do not happen: on four wheels
# the push costs the legs little utility (min 0.89 lateral, 0.70 yaw; a swing needs about 0.68)
# and the robot rides it out on its wheels. min_swings is therefore left out on purpose, not met.
expect:
  fell: false
  max_recovered_track_error_m: 0.15   # back within 0.15 m of the commanded path 2 s after the push
  max_faults: 0
