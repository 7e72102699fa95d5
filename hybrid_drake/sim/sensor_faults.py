"""Sensor fault injection (scenario `sensor_faults`): a failed sensor between the robot's sensor
port and the controller, so the fault path (estimator rejection -> fault -> arbiter) is exercised
end to end in simulation as it would be by a broken cable on the robot."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydrake.systems.framework import BasicVector, Context, LeafSystem

from hybrid_drake.config.scenario import SensorFault

VALUES = {"nan": np.nan, "zero": 0.0, "inf": np.inf}


def faulted(reading: np.ndarray, faults: Sequence[SensorFault], t: float) -> np.ndarray:
    """The reading as the controller sees it at t: replaced while a fault is active."""
    for f in faults:
        if f.start <= t < f.start + f.duration:
            return np.full_like(reading, VALUES[f.value])
    return reading


class SensorFaultInjector(LeafSystem):
    """Passes one sensor port through, replaced during its faults (a pure function of time and input).

    Input ports:
      reading (n)
    Output ports:
      reading_out (n)
    """

    def __init__(self, size: int, faults: Sequence[SensorFault]):
        super().__init__()
        self._faults = tuple(faults)
        self._in = self.DeclareVectorInputPort("reading", size)
        self.DeclareVectorOutputPort("reading_out", size, self._calc)

    def _calc(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(faulted(self._in.Eval(context), self._faults, context.get_time()))
