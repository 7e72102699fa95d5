# Drive straight at 1.5 m/s while the pose height goes down 8 cm, up to +4 cm and back
# (locomotion controller, all legs in contact): the estimator with moving legs (issue 3, part 6).
name: drive_pose_height
duration: 7.0
seed: 0
robot: wheeled_mini_cheetah
plant: {time_step: 0.001, contact_model: point, friction: 0.8}
commands:
  - {t: 0.0, behavior: drive_step, gait: stand, drive_velocity: [0.0, 0.0]}
  - {t: 1.5, drive_velocity: [1.5, 0.0]}
  - {t: 2.5, pose_offset: {height: -0.08}}
  - {t: 4.0, pose_offset: {height: 0.04}}
  - {t: 5.5, pose_offset: {height: 0.0}}
estimator: {variant: wheel_aware, shadow: true}
expect:
  fell: false
  min_distance_m: 6.0
  max_estimator_position_rmse_m: 0.02
