"""The motor drivers' per-frame gains in simulation.

On the robot every Mini Cheetah command frame carries its own kp and kd. Drake's actuator PD has
fixed gains (Kp, Kd, chosen in sim/plant.py), so this system rewrites the desired state the plant's
PD sees so that, at the sample, the torque is the commanded one:

    q_d' = q + (kp / Kp) (q_d - q),   v_d' = v + (kd / Kd) (v_d - v)
    =>  Kp (q_d' - q) + Kd (v_d' - v) = kp (q_d - q) + kd (v_d - v).

It reads the joint state the way the drive's own encoder does (the plant's state), every plant
step. SAP applies the PD implicitly at the next state, which adds Kp dt of damping and Kd dt of
apparent inertia to each joint: small next to the joints' own (documented in the README).
The output is one kernel call (`rescale_desired_into`) per plant step.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, Context, LeafSystem

from hybrid_drake.model.jit import kernel, warm_up


def rescale_desired(desired: np.ndarray, gains: np.ndarray, q: np.ndarray, v: np.ndarray,
                    plant_kp: np.ndarray, plant_kd: np.ndarray) -> np.ndarray:
    """The desired state for a PD with gains (plant_kp, plant_kd) that acts as (kp, kd) = gains at (q, v)."""
    n = len(q)
    kp, kd = gains[:n], gains[n:]
    q_d, v_d = desired[:n], desired[n:]
    return np.concatenate([q + kp / plant_kp * (q_d - q), v + kd / plant_kd * (v_d - v)])


@kernel
def rescale_desired_into(desired: np.ndarray, gains: np.ndarray, x: np.ndarray, q_index: np.ndarray,
                         v_index: np.ndarray, plant_kp: np.ndarray, plant_kd: np.ndarray, out: np.ndarray) -> None:
    """`rescale_desired` with q = x[q_index], v = x[v_index] read from the plant's state, written into out."""
    n = q_index.shape[0]
    for i in range(n):
        q, v = x[q_index[i]], x[v_index[i]]
        out[i] = q + gains[i] / plant_kp[i] * (desired[i] - q)
        out[n + i] = v + gains[n + i] / plant_kd[i] * (desired[n + i] - v)


class DriveGains(LeafSystem):
    """Applies commanded joint gains through the plant's fixed actuator PD.

    Input ports:
      joint_desired_state (2n), joint_gains (2n: kp then kd), plant_state (the plant's full state)
    Output ports:
      plant_desired_state (2n): for the plant's desired_state input.
    """

    def __init__(self, plant_kp: np.ndarray, plant_kd: np.ndarray, q_index: np.ndarray, v_index: np.ndarray,
                 nx: int):
        super().__init__()
        self._kp, self._kd = np.asarray(plant_kp, float), np.asarray(plant_kd, float)
        if np.any(self._kp <= 0.0) or np.any(self._kd <= 0.0):
            raise ValueError("every drive needs Kp > 0 and Kd > 0 in the plant to rescale commanded gains")
        self._qi, self._vi = np.asarray(q_index, dtype=np.int64), np.asarray(v_index, dtype=np.int64)
        n = len(self._qi)
        warm_up((rescale_desired_into, (np.zeros(2 * n), np.ones(2 * n), np.zeros(nx), self._qi, self._vi, self._kp,
                                        self._kd, np.zeros(2 * n))))
        self._desired = self.DeclareVectorInputPort("joint_desired_state", 2 * n)
        self._gains = self.DeclareVectorInputPort("joint_gains", 2 * n)
        self._state = self.DeclareVectorInputPort("plant_state", nx)
        self.DeclareVectorOutputPort("plant_desired_state", 2 * n, self._calc)

    def _calc(self, context: Context, output: BasicVector) -> None:
        rescale_desired_into(self._desired.Eval(context), self._gains.Eval(context), self._state.Eval(context),
                             self._qi, self._vi, self._kp, self._kd, output.get_mutable_value())
