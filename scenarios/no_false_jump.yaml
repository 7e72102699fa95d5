# Issue #12: driving at 1.5 m/s over a 1.5 cm bump: the JumpTrigger sees it in the terrain profile
# and leaves it to the wheels (below controller.jump.trigger_min_height): no jump.
name: no_false_jump
duration: 3.5
seed: 0
terrain:
  obstacles:
    - {center: [2.4, 0.0, 0.0075], size: [0.15, 1.5, 0.015]}
controller: {jump: {trigger: true}}
commands:
  - {t: 0.0, behavior: drive_step, gait: stand}
  - {t: 1.4, drive_velocity: [1.5, 0.0]}
expect:
  fell: false
  max_jump_count: 0
  min_obstacle_contact_s: 0.02   # the wheels did take the bump
  min_distance_m: 2.0
  max_tilt_deg: 20.0
