# Trot forward at 0.5 m/s while driving at 1 m/s: stepping and driving velocities add (Eq. 5.12).
name: trot_while_driving
duration: 6.0
seed: 0
commands:
  - {t: 0.0, behavior: drive_step, gait: stand}
  - {t: 1.5, gait: trot, drive_velocity: [1.0, 0.0], step_velocity: [0.5, 0.0]}
expect:
  fell: false
  min_distance_m: 5.0
  max_faults: 0
