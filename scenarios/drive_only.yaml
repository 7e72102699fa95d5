# Thesis 5.3: trot selected, no stepping velocity, driving 10 s straight at 1.5 m/s. With the
# driving assistant the legs stay on the ground (utility ~1: no swing, Eq. 5.39); with
# controller.assistant.enabled=false the plain trot steps all the way.
name: drive_only
duration: 12.5
seed: 0
commands:
  - {t: 0.0, behavior: drive_step, gait: stand}
  - {t: 1.5, gait: trot, drive_velocity: [1.5, 0.0], step_velocity: [0.0, 0.0]}
# Measured (issue #11): assistant on 0 lift-offs, 40 J of leg work; off 110 lift-offs, 293 J.
expect:
  fell: false
  min_distance_m: 14.0
  max_swings: 0
  max_leg_work_j: 58.0        # 5x below the 293 J of the plain trot (assistant off)
  max_track_error_m: 0.05
  max_faults: 0
