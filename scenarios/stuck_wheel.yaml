# Thesis 5.3, Figure 6.5: driving at 0.5 m/s in trot (no stepping velocity) into a 6 cm step in
# front of the front-right wheel only (taller than the 5 cm wheel radius: it cannot roll up).
# Its utility drops, it swings higher and longer, gets onto the step and the robot carries on.
name: stuck_wheel
duration: 9.0
seed: 0
terrain:
  obstacles:
    - {center: [1.0, -0.115, 0.03], size: [0.4, 0.12, 0.06]}
commands:
  - {t: 0.0, behavior: drive_step, gait: stand}
  - {t: 1.5, gait: trot, drive_velocity: [0.5, 0.0]}
expect:
  fell: false
  max_faults: 0
