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
expect:
  fell: false
  max_faults: 0
