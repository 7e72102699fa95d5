# The IMU's orientation reads NaN for 0.1 s while the robot stands: the estimator rejects the
# samples, reports a fault after controller.estimator.max_consecutive_rejections ticks, the
# arbiter latches it (metrics.json `faults`) and the robot keeps standing on stand/hold.
name: sensor_dropout
duration: 2.5
seed: 0
commands:
  - {t: 0.0, behavior: drive_step, gait: stand}
sensor_faults:
  - {port: imu_orientation, start: 1.5, duration: 0.1}
expect:
  fell: false
  min_faults: 1
  max_faults: 1
  max_tilt_deg: 3.0
