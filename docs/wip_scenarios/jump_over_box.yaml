# NOT IN THE SUITE (issue #12, unfinished): with the defaults of commit time the trigger jumps
# (h_J 0.2 m, speed retained 1.02, no fall) but a wheel grazes the box (min_clearance_m -1 mm) and
# the landing tilts 37 deg. Run: hybrid-drake run docs/wip_scenarios/jump_over_box.yaml
# Issue #12: driving at 1.5 m/s towards a box 10 cm high and 10 cm deep across the path, nothing
# commanded: the JumpTrigger sees it in the terrain profile and jumps; no wheel touches the box.
name: jump_over_box
duration: 4.5
seed: 0
terrain:
  obstacles:
    - {center: [2.6, 0.0, 0.05], size: [0.10, 1.5, 0.10]}
controller: {jump: {trigger: true}}
commands:
  - {t: 0.0, behavior: drive_step, gait: stand}
  - {t: 1.4, drive_velocity: [1.5, 0.0]}
expect:
  fell: false
  min_jump_count: 1
  max_jump_count: 1
  min_clearance_m: 0.0
  min_speed_retained: 0.8
  max_landing_tilt_deg: 20.0
  min_distance_m: 3.5
