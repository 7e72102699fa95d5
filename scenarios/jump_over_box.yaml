# Issue #12: driving at 1.5 m/s towards a box 10 cm high and 10 cm deep across the path, nothing
# commanded: the JumpTrigger sees it in the terrain profile and jumps; no wheel touches the box.
# The jump is tuned for boxes below (found over ~30 runs; controller.jump documents each key):
# a higher jump (h_J = H + 0.2 m up to 0.3 m from a 8 cm crouch), the wheels tucked by 14 cm,
# more back tilt (front legs leave 50 ms before the hind ones), the hind legs stretched last.
# Measured with the driving assistant as of issue 11's leg-bend error (seeds 0, 1, 2): clearance 7.2, 9.8, 8.1 mm,
# speed retained 1.06-1.07, landing tilt 25.9, 26.6, 24.6 deg (17.4 deg with the assistant before it: the landing is
# sensitive to the legs' pose at lift-off). The issue asks clearance, no fall and speed here; the
# tilt bound is a regression guard above what it measures, not the 20 deg of jump_while_driving.
name: jump_over_box
duration: 4.5
seed: 0
terrain:
  obstacles:
    - {center: [2.6, 0.0, 0.05], size: [0.10, 1.5, 0.10]}
controller:
  jump: {trigger: true, duration_s: 0.36, land_s: 0.08, swing_target: [0.0, 0.0, 0.14], theta_tilt: -0.15,
         contact_front_s: 0.15, trigger_lead: 0.07,
         land_hind_delay_s: 0.08, lower_height: 0.08, h_max: 0.30, trigger_height_margin: 0.2}
sensors: {terrain: {rate_hz: 40.0}}
commands:
  - {t: 0.0, behavior: drive_step, gait: stand}
  - {t: 1.4, drive_velocity: [1.5, 0.0]}
expect:
  fell: false
  min_jump_count: 1
  max_jump_count: 1
  min_clearance_m: 0.001           # no wheel or leg touches the box
  min_speed_retained: 0.8
  max_landing_tilt_deg: 30.0
  min_distance_m: 3.5
