"""Which wheels touch something, and whether the robot touches an obstacle: ground truth for
the swing count (metrics `swings`) and for the obstacle checks."""

from __future__ import annotations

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
        wheel_bodies = [int(plant.GetBodyByName(f"{n}_link").index()) for n in robot.wheel_joint_names]
        self._world = int(plant.world_body().index())
        # Per body index: its wheel (0-3) or -1; a list lookup is the cheapest per contact pair.
        self._wheel_of = [-1] * plant.num_bodies()
        for wheel, body in enumerate(wheel_bodies):
            self._wheel_of[body] = wheel
        self._results = self.DeclareAbstractInputPort(
            "contact_results", plant.get_contact_results_output_port().Allocate())
        state = self.DeclareDiscreteState(5)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareStateOutputPort("contacts", state)

    def _update(self, context: Context, state: DiscreteValues) -> None:
        results = self._results.Eval(context)
        touching = [0.0] * 5
        wheel_of, world = self._wheel_of, self._world
        for i in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(i)
            a, b = int(info.bodyA_index()), int(info.bodyB_index())
            for body in (a, b):
                if wheel_of[body] >= 0:
                    touching[wheel_of[body]] = 1.0
            if a == world or b == world:
                touching[4] = 1.0
        state.set_value(0, touching)
