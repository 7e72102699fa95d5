# A run for `hybrid-drake hardware hardware/wheeled_mini_cheetah.yaml --bus virtual --commands
# hardware/trot_then_drive.yaml --duration 60` (issue 15's "Done when"): stand up, trot in place,
# then drive at 1 m/s on the stepping-free driving gait (scenario timeline format, times in s).
locomotion: true
mpc_execution: process    # the MPC in a worker process beside the loop (thesis 5.5)
estimator: {shadow: false}   # diagnostics only: off the 500 Hz path on the robot
commands:
  - {t: 0.0, behavior: drive_step, gait: stand}
  - {t: 2.0, gait: trot}
  - {t: 30.0, gait: stand, drive_velocity: [1.0, 0.0]}
