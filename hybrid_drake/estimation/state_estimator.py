"""StateEstimator: the Kalman filter of thesis 4.3 as a Drake LeafSystem (block "StateEstimator" of Figure 5.1).

Input ports (robot_interface.ROBOT_OUTPUTS, plus the planned contacts):
  imu_orientation (4: w, x, y, z of B in G), imu_angular_velocity (3, B),
  imu_linear_acceleration (3, specific force in B), leg_joint_position (12), leg_joint_velocity (12),
  wheel_position (4), wheel_velocity (4),
  contact_schedule (8, optional): planned contact s_phi per leg (FR, FL, HR, HL; 1 contact, 0 swing),
    then the phase through the leg's current contact or swing sub-phase in [0, 1] (Eq. 4.8); a
    negative phase means "no phase": P(c) = s_phi. Unconnected: every leg in contact, P(c) = 1.
Output ports (state outputs, written by the update, so no direct feedthrough):
  estimated_state (31): the contract of model/estimated_state.py (position and velocity in G,
    orientation as quaternion and as the thesis's Euler angles, angular velocity in G and in B,
    contact points in G). Zero (identity orientation) until the first valid sample.
  estimator_diagnostics (4): rejected samples by cause (non_finite, stale_imu, wheel_jump), total.
  fault (1): 0, or 1 + the index into FAULT_CAUSES once `max_consecutive_rejections` samples in a
    row were rejected (stays set: the arbiter latches it anyway).

State: discrete vectors only, written by a periodic unrestricted update at rate_hz: the filter's
state vector (kalman.FilterState's layout), the two published vectors, the fault's run of
rejections and code, and a histogram of the update's own time (`timing_ms`). Nothing mutable lives
on the system. The update is two kernel calls (kalman_kernels.py) that write the new state in
place. Unrestricted, not discrete: Drake applies unrestricted updates before the discrete ones of
the same instant, so a block updating at the estimator's time (stagger 0) reads this tick's
estimate, not the last one (test_controller_contract's latency tests).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import Context, DiagramBuilder, LeafSystem, OutputPort, State

from hybrid_drake.config.estimator_config import EstimatorConfig
from hybrid_drake.estimation.kalman import DEFAULT_SCHEDULE, FilterState, KalmanEstimator
from hybrid_drake.estimation.kalman_kernels import D_TOTAL
from hybrid_drake.model.estimated_state import ESTIMATED_STATE_FIELDS, EstimatedState  # noqa: F401 (re-export)
from hybrid_drake.model.input_bus import BusSignal, connect
from hybrid_drake.model.robot_interface import CONTACT_SCHEDULE_SIZE, ROBOT_OUTPUTS
from hybrid_drake.model.robot_model import RobotModel
from hybrid_drake.model.tick_timing import TickHistogram

TIMING = TickHistogram(bin_us=2.0)  # update-time histogram: 2 us bins up to 4 ms
SENSOR_PORTS = tuple(ROBOT_OUTPUTS)
FAULT_CAUSES = ("samples_rejected",)


class StateEstimator(LeafSystem):
    """See the module docstring for ports and state."""

    def __init__(self, robot: RobotModel, config: EstimatorConfig, rate_hz: float = 500.0, offset_s: float = 0.0):
        super().__init__()
        wheels = [robot.joint_names.index(name) for name in robot.wheel_joint_names]
        wheel_limit = float(np.min(robot.velocity_limits[wheels]))
        self._kf = KalmanEstimator(robot.leg_geometry, config, wheel_limit, robot.params.hall_pulses_per_rev, rate_hz)
        self.variant = config.variant
        self._inputs = [self.DeclareVectorInputPort(name, size) for name, size in ROBOT_OUTPUTS.items()]
        assert tuple(ROBOT_OUTPUTS) == ("imu_orientation", "imu_angular_velocity", "imu_linear_acceleration",
                                        "leg_joint_position", "leg_joint_velocity", "wheel_position",
                                        "wheel_velocity")  # the order of KalmanEstimator.step_into
        self._schedule = self.DeclareVectorInputPort("contact_schedule", CONTACT_SCHEDULE_SIZE)
        initial = self._kf.initial_state()
        self._filter_index = self.DeclareDiscreteState(initial.vec.copy())
        # The published vectors are what the filter state implies, written by the same update, so
        # the output ports are plain state outputs (no Python call per evaluation).
        self._estimate_index = self.DeclareDiscreteState(self._kf.estimate(initial))
        self._diagnostics_index = self.DeclareDiscreteState(self._kf.diagnostics(initial))
        self._run_index = self.DeclareDiscreteState(1)  # rejected samples in a row
        self._fault_index = self.DeclareDiscreteState(1)  # fault code
        self._timing_index = self.DeclareDiscreteState(TIMING.empty())
        self._max_rejections = config.max_consecutive_rejections
        self.DeclarePeriodicUnrestrictedUpdateEvent(1.0 / rate_hz, offset_s, self._update)
        self.DeclareStateOutputPort("estimated_state", self._estimate_index)
        self.DeclareStateOutputPort("estimator_diagnostics", self._diagnostics_index)
        self.DeclareStateOutputPort("fault", self._fault_index)

    def filter_state(self, context: Context) -> FilterState:
        """The filter's state in a context (a copy)."""
        m = self._kf.model
        return FilterState(context.get_discrete_state(self._filter_index).get_value().copy(), m.n, m.m)

    def _update(self, context: Context, full_state: State) -> None:
        start = time.perf_counter()
        state = full_state.get_mutable_discrete_state()  # starts as the Context's
        sensors = [port.Eval(context) for port in self._inputs]
        schedule = self._schedule.Eval(context) if self._schedule.HasValue(context) else DEFAULT_SCHEDULE
        diagnostics = state.get_mutable_value(self._diagnostics_index)
        rejected_before = float(diagnostics[D_TOTAL])
        self._kf.step_into(context.get_discrete_state(self._filter_index).get_value(), *sensors, schedule,
                           state.get_mutable_value(self._filter_index))
        self._kf.outputs_into(state.get_value(self._filter_index), state.get_mutable_value(self._estimate_index),
                              diagnostics)
        run = state.get_mutable_value(self._run_index)
        run[0] = run[0] + 1.0 if diagnostics[D_TOTAL] > rejected_before else 0.0
        if run[0] >= self._max_rejections:  # 1 + the index of FAULT_CAUSES' samples_rejected
            state.get_mutable_value(self._fault_index)[0] = 1.0 + FAULT_CAUSES.index("samples_rejected")
        hist = state.get_mutable_vector(self._timing_index)
        b = TIMING.bin_of(time.perf_counter() - start)
        hist.SetAtIndex(b, hist.GetAtIndex(b) + 1.0)

    def timing_ms(self, context: Context) -> list[float | None]:
        """(p50, p99) of this estimator's update time in a context, ms (the LeafSystem update, all in)."""
        return TIMING.percentiles_ms(context.get_discrete_state(self._timing_index).get_value())


@dataclass
class Estimators:
    """The selected estimator (feeds the controller) and the shadow (the other variant, beside it)."""

    selected: StateEstimator
    shadow: StateEstimator | None


def add_estimators(builder: DiagramBuilder, robot: RobotModel, config: EstimatorConfig,
                   sensors: dict[str, OutputPort | BusSignal], contact_schedule: OutputPort | None = None,
                   rate_hz: float = 500.0, offset_s: float = 0.0, shadow: bool = True) -> Estimators:
    """Adds the selected variant and (with `shadow`) the other one, both reading the same sensor ports."""
    other = "baseline" if config.variant == "wheel_aware" else "wheel_aware"
    systems = []
    chosen = ((config.variant, "state_estimator"), (other, "state_estimator_shadow"))
    for variant, name in chosen if shadow else chosen[:1]:
        cfg = EstimatorConfig(**{**vars(config), "variant": variant})
        system = builder.AddNamedSystem(name, StateEstimator(robot, cfg, rate_hz, offset_s))
        for port in SENSOR_PORTS:
            connect(builder, sensors[port], system.GetInputPort(port))
        if contact_schedule is not None:
            builder.Connect(contact_schedule, system.GetInputPort("contact_schedule"))
        systems.append(system)
    return Estimators(systems[0], systems[1] if shadow else None)
