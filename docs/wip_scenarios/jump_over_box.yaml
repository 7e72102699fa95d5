# NOT IN THE SUITE (issue #12, unfinished). With the overrides below (the best of ~25 tried) the
# trigger jumps (h_J 0.30 m, rise 0.20 m, speed retained 1.06, no fall) and the front wheels clear
# the box, but the hind wheels skim its top rear edge: min_clearance_m -0.36 mm (SceneGraph signed
# distance; the contact monitor saw no contact force), body tilt 31 deg. At 2 m/s, with lower_height
# 0.05, h_max 0.28, margin 0.18, a 12 cm box was cleared by 14 mm (wheel-sphere bound).
# Run: hybrid-drake run docs/wip_scenarios/jump_over_box.yaml
# Issue #12: driving at 1.5 m/s towards a box 10 cm high and 10 cm deep across the path, nothing
# commanded: the JumpTrigger sees it in the terrain profile and jumps; no wheel touches the box.
name: jump_over_box
duration: 4.5
seed: 0
terrain:
  obstacles:
    - {center: [2.6, 0.0, 0.05], size: [0.10, 1.5, 0.10]}
controller:
  jump: {trigger: true, duration_s: 0.36, land_s: 0.08, swing_target: [0.0, 0.0, 0.12], theta_tilt: -0.15,
         contact_front_s: 0.15, trigger_lead: 0.10,
         land_hind_delay_s: 0.08, lower_height: 0.08, h_max: 0.30, trigger_height_margin: 0.2}
sensors: {terrain: {rate_hz: 40.0}}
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
