# Stand up, then drive straight at 2 m/s for 5 s on the wheels (locomotion controller, all legs
# in contact): the state estimator's driving test (issue 3, thesis 4.3). metrics.json's
# estimator_shadow holds the open Mini Cheetah estimator run beside it on the same sensors.
name: drive_straight_2mps
duration: 7.0
seed: 0
robot: wheeled_mini_cheetah
plant: {time_step: 0.001, contact_model: point, friction: 0.8}
commands:
  - {t: 0.0, behavior: drive_step, gait: stand, drive_velocity: [0.0, 0.0]}
  - {t: 1.5, drive_velocity: [2.0, 0.0]}
estimator: {variant: wheel_aware, shadow: true}
expect:
  fell: false
  max_velocity_tracking_rmse_mps: 0.1  # issue 7: after the first second on the straight runs
  max_faults: 0
  min_distance_m: 8
  max_speed_error_pct: 1.0  # issue 4: the wheel loop holds the commanded speed
  max_estimator_position_rmse_m: 0.02
