# Drive over a low box lying across the path: the wheels must hit it (collision works) and
# roll over it on the locomotion controller, all legs in contact.
name: obstacle_bump
duration: 5.5
seed: 0
terrain:
  obstacles:
    - {center: [1.2, 0.0, 0.0075], size: [0.15, 1.5, 0.015]}
commands:
  - {t: 0.0, behavior: drive_step, gait: stand}
  - {t: 1.5, drive_velocity: [1.0, 0.0]}
expect:
  fell: false
  min_distance_m: 2.5
  min_obstacle_contact_s: 0.1
  max_tilt_deg: 20.0
