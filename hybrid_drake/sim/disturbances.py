"""The scenario's pushes: external wrenches on the body, world frame."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.systems.framework import Context, LeafSystem

from hybrid_drake.config.scenario import Disturbance


def wrench_at(pushes: Sequence[Disturbance], t: float) -> np.ndarray:
    """Sum of the pushes active at t as (torque 3, force 3), world frame."""
    w = np.zeros(6)
    for p in pushes:
        if p.start <= t < p.start + p.duration:
            w += np.concatenate([p.torque, p.force])
    return w


class Pushes(LeafSystem):
    """External wrenches on one body, a pure function of time.

    Output ports:
      spatial_forces (abstract list of ExternallyAppliedSpatialForce), for the plant's
      applied_spatial_force input.
    Input ports (with `extra_input`):
      extra_wrench (6): torque then force in G added to the scenario's, e.g. a push from the browser.
    """

    def __init__(self, body_index, pushes: Sequence[Disturbance], extra_input: bool = False):
        super().__init__()
        self._body_index, self._pushes = body_index, tuple(pushes)
        self._extra = self.DeclareVectorInputPort("extra_wrench", 6) if extra_input else None
        self.DeclareAbstractOutputPort(
            "spatial_forces", lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]), self._calc)

    def _calc(self, context: Context, output) -> None:
        w = wrench_at(self._pushes, context.get_time())
        if self._extra is not None:
            w = w + self._extra.Eval(context)
        force = ExternallyAppliedSpatialForce()
        force.body_index = self._body_index
        force.F_Bq_W = SpatialForce(w[:3], w[3:])
        output.set_value([force])
