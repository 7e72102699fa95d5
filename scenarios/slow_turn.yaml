# Thesis 5.3: a slow turn while driving, yaw rate 0.3 rad/s at 0.5 m/s in trot. The non-steerable
# wheels turn only through small swings (the assistant keeps them low).
name: slow_turn
duration: 8.0
seed: 0
commands:
  - {t: 0.0, behavior: drive_step, gait: stand}
  - {t: 1.5, gait: trot, drive_velocity: [0.5, 0.0], yaw_rate: 0.3}
expect:
  fell: false
  max_yaw_rate_rmse_radps: 0.1
  max_faults: 0
