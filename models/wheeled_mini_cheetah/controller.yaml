# Controller defaults for this robot (hybrid_drake/controller_config.py documents every
# field). Scenarios override any of them under `controller:`.
rates: {estimator_hz: 500.0, wbic_hz: 500.0, mpc_hz: 80.0, planner_hz: 80.0}
gains:
  # Joint PD in the motor drivers. Stiffer than Cheetah-Software's WBIC joint gains
  # (3/1, 0.2) because the hold behaviour relies on them alone, with gravity feed-forward.
  kp_leg: [60.0, 60.0, 60.0]
  kd_leg: [1.5, 1.5, 1.5]
  kd_wheel: 0.4
hold:
  stand_up_duration: 1.0
  gravity_feedforward: true
wheel:
  # ODrive velocity mode beyond the D gain: the integrator removes the steady speed error the
  # wheel hub's viscous damping leaves behind a D-only loop; the feed-forward cancels that damping.
  ki: 4.0
  integrator_limit: 0.5
  feedforward: true
