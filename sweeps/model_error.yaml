# Model and sensor error while trotting and driving at 1 m/s: ground friction 0.4-1.0 and
# constant IMU biases (gyro roll rate, forward acceleration), each run with its own sensor-noise
# seed. Mass (+-20 %) and latency join when the scenario has fields for them: the plant's
# model is the controller's, and the sensors have no delay yet.
# A small run: hybrid-drake sweep sweeps/model_error.yaml --samples 12
name: model_error
scenario: trot_while_driving
samples: 48
seed: 0
set:
  - duration=4.0
parameters:
  friction:
    uniform: [0.4, 1.0]
    set: [{path: plant.friction}]
  gyro_bias_radps:
    normal: [0.0, 0.02]
    set: [{path: sensors.imu.gyro_bias, along: [1.0, 0.0, 0.0]}]
  accel_bias_mps2:
    normal: [0.0, 0.2]
    set: [{path: sensors.imu.accel_bias, along: [1.0, 0.0, 0.0]}]
expect: {fell: false, max_faults: 0}
time_limit_s: 300
bins: {friction: 3, gyro_bias_radps: 3, accel_bias_mps2: 3}
plots:
  - {kind: map, x: friction, y: gyro_bias_radps}
  - {kind: map, x: friction, y: accel_bias_mps2, metric: velocity_tracking_rmse_mps}
