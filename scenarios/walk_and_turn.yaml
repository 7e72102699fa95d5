# Figure 6.2: walk forward and turn left at once, the wheel-aware estimator against the open
# Mini Cheetah one (estimator_shadow) on the same sensors.
name: walk_and_turn
duration: 8.0
seed: 0
commands:
  - {t: 0.0, behavior: drive_step, gait: stand}
  - {t: 1.5, gait: walk, step_velocity: [0.3, 0.0], yaw_rate: 0.3}
estimator: {variant: wheel_aware, shadow: true}
expect:
  fell: false
  max_yaw_rate_rmse_radps: 0.1
  min_final_yaw_rad: 1.5
  max_estimator_to_shadow_rmse_ratio: 0.2
  max_faults: 0
