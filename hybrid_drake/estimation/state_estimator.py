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

State: one abstract value (the filter's FilterState plus a histogram of update times) and the
two published vectors, all written by a periodic unrestricted update at rate_hz.
Nothing mutable lives on the system.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import Context, DiagramBuilder, LeafSystem, OutputPort, State

from hybrid_drake.config.estimator_config import EstimatorConfig
from hybrid_drake.estimation.kalman import (
    FilterState,
    KalmanEstimator,
    SensorSample,
)
from hybrid_drake.model.estimated_state import ESTIMATED_STATE_FIELDS, EstimatedState  # noqa: F401 (re-export)
from hybrid_drake.model.robot_interface import CONTACT_SCHEDULE_SIZE, ROBOT_OUTPUTS
from hybrid_drake.model.robot_model import RobotModel
from hybrid_drake.model.tick_timing import TickHistogram

DEFAULT_SCHEDULE = np.array([1.0] * 4 + [-1.0] * 4)
TIMING = TickHistogram(bin_us=2.0)  # update-time histogram: 2 us bins up to 4 ms
SENSOR_PORTS = tuple(ROBOT_OUTPUTS)
FAULT_CAUSES = ("samples_rejected",)


@dataclass(frozen=True)
class EstimatorContextState:
    """The abstract state: the filter state and the histogram of its update times."""

    filter: FilterState
    timing_hist: np.ndarray  # TIMING's counts

    def __deepcopy__(self, memo) -> EstimatorContextState:
        return self  # a value (see FilterState.__deepcopy__); the histogram is replaced, never written


class StateEstimator(LeafSystem):
    """See the module docstring for ports and state."""

    def __init__(self, robot: RobotModel, config: EstimatorConfig, rate_hz: float = 500.0, offset_s: float = 0.0):
        super().__init__()
        wheel_limit = float(np.min(robot.velocity_limits[3::4]))
        self._kf = KalmanEstimator(robot.leg_geometry, config, wheel_limit, robot.params.hall_pulses_per_rev, rate_hz)
        self.variant = config.variant
        self._inputs = {name: self.DeclareVectorInputPort(name, size) for name, size in ROBOT_OUTPUTS.items()}
        self._schedule = self.DeclareVectorInputPort("contact_schedule", CONTACT_SCHEDULE_SIZE)
        initial = EstimatorContextState(self._kf.initial_state(), TIMING.empty())
        self._state_index = self.DeclareAbstractState(AbstractValue.Make(initial))
        # The published vectors are copies of what the filter state implies, written by the same
        # update, so the output ports are plain state outputs (no Python call per evaluation).
        self._estimate_index = self.DeclareDiscreteState(self._kf.estimate(initial.filter))
        self._diagnostics_index = self.DeclareDiscreteState(self._kf.diagnostics(initial.filter))
        # [rejected samples in a row, fault code]
        self._fault_index = self.DeclareDiscreteState(2)
        self._max_rejections = config.max_consecutive_rejections
        self.DeclarePeriodicUnrestrictedUpdateEvent(1.0 / rate_hz, offset_s, self._update)
        self.DeclareStateOutputPort("estimated_state", self._estimate_index)
        self.DeclareStateOutputPort("estimator_diagnostics", self._diagnostics_index)
        self.DeclareVectorOutputPort("fault", 1, self._calc_fault,
                                     prerequisites_of_calc={self.discrete_state_ticket(self._fault_index)})

    def _read(self, context: Context) -> EstimatorContextState:
        return context.get_abstract_state(self._state_index).get_value()

    def _update(self, context: Context, state: State) -> None:
        start = time.perf_counter()
        get = {name: port.Eval(context) for name, port in self._inputs.items()}
        schedule = self._schedule.Eval(context) if self._schedule.HasValue(context) else DEFAULT_SCHEDULE
        sample = SensorSample(get["imu_orientation"], get["imu_angular_velocity"], get["imu_linear_acceleration"],
                              get["leg_joint_position"], get["leg_joint_velocity"], get["wheel_position"],
                              get["wheel_velocity"], schedule)
        old = self._read(context)
        new_filter = self._kf.step(old.filter, sample)
        hist = TIMING.add(old.timing_hist, time.perf_counter() - start)
        state.get_mutable_abstract_state(self._state_index).set_value(EstimatorContextState(new_filter, hist))
        state.get_mutable_discrete_state(self._estimate_index).SetFromVector(self._kf.estimate(new_filter))
        diagnostics = self._kf.diagnostics(new_filter)
        run, code = context.get_discrete_state(self._fault_index).get_value()
        run = run + 1 if sum(new_filter.rejected) > sum(old.filter.rejected) else 0
        if run >= self._max_rejections:
            code = 1
        state.get_mutable_discrete_state(self._diagnostics_index).SetFromVector(diagnostics)
        state.get_mutable_discrete_state(self._fault_index).SetFromVector([run, code])

    def _calc_fault(self, context: Context, output) -> None:
        output.SetAtIndex(0, context.get_discrete_state(self._fault_index).GetAtIndex(1))

    def timing_ms(self, context: Context) -> list[float | None]:
        """(p50, p99) of this estimator's update time in a context, ms (the LeafSystem update, all in)."""
        return TIMING.percentiles_ms(self._read(context).timing_hist)


@dataclass
class Estimators:
    """The selected estimator (feeds the controller) and the shadow (the other variant, beside it)."""

    selected: StateEstimator
    shadow: StateEstimator | None


def add_estimators(builder: DiagramBuilder, robot: RobotModel, config: EstimatorConfig,
                   sensors: dict[str, OutputPort], contact_schedule: OutputPort | None = None,
                   rate_hz: float = 500.0, offset_s: float = 0.0, shadow: bool = True) -> Estimators:
    """Adds the selected variant and (with `shadow`) the other one, both reading the same sensor ports."""
    other = "baseline" if config.variant == "wheel_aware" else "wheel_aware"
    systems = []
    chosen = ((config.variant, "state_estimator"), (other, "state_estimator_shadow"))
    for variant, name in chosen if shadow else chosen[:1]:
        cfg = EstimatorConfig(**{**vars(config), "variant": variant})
        system = builder.AddNamedSystem(name, StateEstimator(robot, cfg, rate_hz, offset_s))
        for port in SENSOR_PORTS:
            builder.Connect(sensors[port], system.GetInputPort(port))
        if contact_schedule is not None:
            builder.Connect(contact_schedule, system.GetInputPort("contact_schedule"))
        systems.append(system)
    return Estimators(systems[0], systems[1] if shadow else None)
