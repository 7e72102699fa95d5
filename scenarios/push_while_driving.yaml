# Thesis 5.3, Figure 6.3: driving at 1 m/s (no stepping velocity), a lateral push of 60 N for
# 0.1 s. The legs bend sideways over wheels that cannot roll sideways (Eq. 5.35), their utilities
# drop, and the assistant lets them make corrective side steps (Eq. 5.23) while the others drive.
# Gait walk: one leg at a time, so three wheels stay down. In trot the push (60 N at body height
# over a 23 cm track) already unloads the right wheels, and lifting a diagonal pair then leaves one
# wheel carrying the robot: measured, it tips over. The landings are measured from the shoulder
# where the body is (footstep.landing_from_estimate): from the planned one, up to 15 cm away on
# the track, a side step lands beside the body.
name: push_while_driving
duration: 8.0
seed: 0
disturbances:
  - {start: 4.0, duration: 0.1, force: [0.0, 60.0, 0.0]}
commands:
  - {t: 0.0, behavior: drive_step, gait: stand}
  - {t: 1.5, gait: walk, drive_velocity: [1.0, 0.0]}
controller:
  footstep: {landing_from_estimate: true}
# Measured (issue #11): 10 side steps, cross-track error at most 0.071 m and 0.006 m from 2 s
# after the push, tilt at most 9.4 deg; assistant off (plain walk): see the issue's table.
expect:
  fell: false
  min_swings: 4                       # corrective side steps
  max_track_error_m: 0.15
  max_recovered_track_error_m: 0.05   # back on the commanded path within 2 s of the push
  max_tilt_deg: 20.0
  max_faults: 0
