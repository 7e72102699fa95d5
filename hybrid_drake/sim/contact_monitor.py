"""Which wheels touch something, and whether the robot touches an obstacle: ground truth for
the swing count (metrics `swings`) and for the obstacle checks."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from hybrid_drake.model.robot_model import RobotModel


class ContactMonitor(LeafSystem):
    """Samples the plant's contact results.

    Input ports:
      contact_results (abstract ContactResults, from the plant)
    Output ports (from discrete state):
      contacts (5): 1 for each wheel (FR, FL, HR, HL) touching anything, then 1 if any
        robot body touches an obstacle (geometry welded to the world body).
    """

    def __init__(self, plant, robot: RobotModel, period: float):
        super().__init__()
        self._wheel_bodies = [int(plant.GetBodyByName(f"{n}_link").index()) for n in robot.wheel_joint_names]
        self._world = int(plant.world_body().index())
        self._results = self.DeclareAbstractInputPort(
            "contact_results", plant.get_contact_results_output_port().Allocate())
        state = self.DeclareDiscreteState(5)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareStateOutputPort("contacts", state)

    def _update(self, context: Context, state: DiscreteValues) -> None:
        results = self._results.Eval(context)
        touching = np.zeros(5)
        for i in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(i)
            bodies = (int(info.bodyA_index()), int(info.bodyB_index()))
            for body in bodies:
                if body in self._wheel_bodies:
                    touching[self._wheel_bodies.index(body)] = 1.0
            if self._world in bodies:
                touching[4] = 1.0
        state.set_value(0, touching)
