"""Which wheels touch something: ground truth for the swing count (metrics `swings`)."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from hybrid_drake.robot_model import RobotModel


class ContactMonitor(LeafSystem):
    """Samples the plant's contact results: 1 for each wheel (FR, FL, HR, HL) in contact.

    Input ports:
      contact_results (abstract ContactResults, from the plant)
    Output ports:
      wheel_contact (4), from discrete state.
    """

    def __init__(self, plant, robot: RobotModel, period: float):
        super().__init__()
        self._wheel_bodies = [int(plant.GetBodyByName(f"{n}_link").index()) for n in robot.wheel_joint_names]
        self._results = self.DeclareAbstractInputPort(
            "contact_results", plant.get_contact_results_output_port().Allocate())
        state = self.DeclareDiscreteState(4)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareStateOutputPort("wheel_contact", state)

    def _update(self, context: Context, state: DiscreteValues) -> None:
        results = self._results.Eval(context)
        touching = np.zeros(4)
        for i in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(i)
            for body in (int(info.bodyA_index()), int(info.bodyB_index())):
                if body in self._wheel_bodies:
                    touching[self._wheel_bodies.index(body)] = 1.0
        state.set_value(0, touching)
