# Jump over a box while driving: box height 0-20 cm, speed 0.5-2.5 m/s. The box is placed
# where the robot is about 1.1 s after it starts driving (x = 0.4 m + 1.1 s * speed), so the
# jump commanded at t = 2.5 s meets it at every speed. Until jumping lands (issue 10) the jump
# command changes nothing and `jump.min_clearance_m` is null: the sweep measures driving into
# the box. A small run: hybrid-drake sweep sweeps/jump_boxes.yaml --samples 8
name: jump_boxes
scenario: obstacle_bump
samples: 32
seed: 0
set:
  - duration=4.5
  - "commands=[{t: 0.0, behavior: drive_step, gait: stand}, {t: 1.5, drive_velocity: [1.0, 0.0]},
     {t: 2.5, behavior: jump, jump_height: 0.25}]"
  - "terrain.obstacles=[{center: [1.5, 0.0, 0.05], size: [0.10, 1.5, 0.10]}]"
parameters:
  box_height_m:
    uniform: [0.0, 0.20]
    set:
      - {path: "terrain.obstacles[0].size[2]", offset: 0.002}  # a box needs a height: 2 mm at "0"
      - {path: "terrain.obstacles[0].center[2]", scale: 0.5, offset: 0.001}
  speed_mps:
    uniform: [0.5, 2.5]
    set:
      - {path: "commands[1].drive_velocity[0]"}
      - {path: "terrain.obstacles[0].center[0]", scale: 1.1, offset: 0.4}
expect: {fell: false}
time_limit_s: 300
bins: {box_height_m: 4, speed_mps: 4}
plots:
  - {kind: map, x: speed_mps, y: box_height_m}
  - {kind: map, x: speed_mps, y: box_height_m, metric: jump.min_clearance_m}
