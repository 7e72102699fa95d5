# Push recovery while driving: one 0.1 s push of 0-150 N from any horizontal direction, 1.5 s
# after the robot starts driving at 1 m/s. Success: it did not fall.
# A small run: hybrid-drake sweep sweeps/push_recovery.yaml --samples 16
name: push_recovery
scenario: drive_straight
samples: 64
seed: 0
set:
  - duration=4.0
  - "disturbances=[{start: 3.0, duration: 0.1, force: [0.0, 0.0, 0.0]}]"
parameters:
  push_force_n: {uniform: [0.0, 150.0]}
  push_direction_deg: {uniform: [0.0, 360.0]}  # 0: pushed forward, 90: to the left
planar:
  - {path: "disturbances[0].force", magnitude: push_force_n, direction_deg: push_direction_deg}
expect: {fell: false}
time_limit_s: 300
bins: {push_force_n: 5, push_direction_deg: 4}
plots:
  - {kind: polar, x: push_direction_deg, y: push_force_n}
