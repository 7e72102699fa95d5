# Stand up, then drive straight at 1 m/s for 5 s on the wheels (locomotion controller, all legs
# in contact).
name: drive_straight
duration: 6.5
seed: 0
robot: wheeled_mini_cheetah
plant: {time_step: 0.001, contact_model: point, friction: 0.8}
commands:
  - {t: 0.0, behavior: drive_step, gait: stand, drive_velocity: [0.0, 0.0]}
  - {t: 1.5, drive_velocity: [1.0, 0.0]}
estimator: {variant: wheel_aware}
expect:
  fell: false
  max_velocity_tracking_rmse_mps: 0.1  # issue 7: after the first second on the straight runs
  max_faults: 0
  min_distance_m: 4.0
