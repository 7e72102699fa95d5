"""Command arbiter: which controller's joint command reaches the joint controller (Figure 5.1's
last stage before the drives), and the one place where faults are latched and reported.

Candidates are the locomotion controller (MPC + WBIC + wheel controller, issue #7; its ports
stay unconnected until it lands) and stand/hold, which is the start-up behaviour and the
fallback. Every block that can fail publishes a `fault` code (0 = fine, k = its k-th cause);
the arbiter latches the first fault of each block with its time, and also checks the chosen
command itself: a non-finite entry or one outside the URDF limits is a fault of the block that
sent it. Policy, per tick:
  * locomotion is used when it is connected, the stand-up has finished, and no block but
    stand/hold has a latched fault; entering it, the command blends from hold to
    locomotion over `handover_s` so that no joint command jumps (leaving it on a fault is at once);
  * otherwise stand/hold;
  * if the hold command itself is bad, damping: hold the measured joint angles, zero velocity
    and torque. The published command is always finite and within limits.
The hold command is read (and checked) only on the ticks that may use it: every tick but those in
locomotion past the hand-over blend. So stand/hold, which computes its command when it is read,
does no work while the locomotion controller drives (issue 10); a fault switches back at once, to
the command stand/hold's last tick gives.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from hybrid_drake.model.commands import MODIFIED_COMMAND_SIZE
from hybrid_drake.model.jit import kernel, warm_up
from hybrid_drake.model.robot_interface import CONTACT_SCHEDULE_SIZE, N_JOINTS
from hybrid_drake.model.robot_model import RobotModel

MODES = ("hold", "locomotion", "damping")
COMMAND_CAUSES = ("non_finite_command", "command_out_of_limits")
# Blocks whose command the arbiter checks. Locomotion depends on every block but stand/hold: a
# latched fault of any other block (estimator, MPC, WBIC, ...) hands the robot to stand/hold.
COMMAND_SOURCES = ("stand_hold", "locomotion")
HOLD_NEEDS = ("stand_hold",)
GAIN_MAX = (500.0, 50.0)  # kp N m/rad, kd N m s/rad: the ranges the joint-gain config allows


# The `faults` port: per block, in FaultTable.blocks' order, the latched cause's code (0 none, k the
# k-th of its causes) and the time it latched, at FAULT_STRIDE i + FAULT_CODE / FAULT_T.
FAULT_CODE, FAULT_T, FAULT_STRIDE = 0, 1, 2


@dataclass(frozen=True)
class FaultTable:
    """Block names and their cause names; the `faults` port holds (code, t) per block in this order."""

    blocks: tuple[str, ...]
    causes: tuple[tuple[str, ...], ...]

    def decode(self, faults: np.ndarray) -> list[dict]:
        """metrics.json `faults`: [{t, block, cause}] for every latched fault, by time."""
        out = []
        for i, (block, causes) in enumerate(zip(self.blocks, self.causes, strict=True)):
            code = int(faults[FAULT_STRIDE * i + FAULT_CODE])
            if code > 0:
                out.append({"t": float(faults[FAULT_STRIDE * i + FAULT_T]), "block": block, "cause": causes[code - 1]})
        return sorted(out, key=lambda f: f["t"])


@kernel
def check_command(desired: np.ndarray, tau: np.ndarray, q_lo: np.ndarray, q_hi: np.ndarray, v_max: np.ndarray,
                  tau_max: np.ndarray, gains: np.ndarray, kp_max: float, kd_max: float) -> int:
    """0 if a joint command (desired q then qdot, tau; gains kp then kd) is finite and within limits,
    else the 1-based index into COMMAND_CAUSES: 1 when any entry of desired, tau or the gains is not
    finite (checked before any limit), 2 when a gain is outside [0, kp_max] / [0, kd_max] or q, qdot,
    tau are beyond the limits (by more than 1e-9)."""
    n = tau.shape[0]
    for x in desired:
        if not math.isfinite(x):
            return 1
    for x in tau:
        if not math.isfinite(x):
            return 1
    for x in gains:
        if not math.isfinite(x):
            return 1
    for i in range(gains.shape[0]):
        if gains[i] < 0.0 or gains[i] > (kp_max if i < n else kd_max):
            return 2
    tol = 1e-9
    for i in range(n):
        q, v = desired[i], desired[n + i]
        if q < q_lo[i] - tol or q > q_hi[i] + tol or abs(v) > v_max[i] + tol or abs(tau[i]) > tau_max[i] + tol:
            return 2
    return 0


def choose_mode(locomotion_available: bool, stood_up: bool, latched: dict[str, int], hold_ok: bool) -> int:
    """Index into MODES from the policy of the module docstring."""
    if locomotion_available and stood_up and not any(code for b, code in latched.items() if b not in HOLD_NEEDS):
        return 1
    return 0 if hold_ok else 2


def blend(hold: tuple[np.ndarray, ...], loco: tuple[np.ndarray, ...], s: float) -> tuple[np.ndarray, ...]:
    """Smooth hand-over hold -> locomotion of each array: weight w = 3 s^2 - 2 s^3 of the locomotion one."""
    s = min(max(s, 0.0), 1.0)
    w = s * s * (3.0 - 2.0 * s)
    return tuple((1.0 - w) * h + w * c for h, c in zip(hold, loco, strict=True))


def damping_command(q_measured_legs: np.ndarray, wheel_position: np.ndarray, q_lo: np.ndarray,
                    q_hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Hold where the joints are, at rest, without torque; non-finite readings become the limit midpoint."""
    q = np.concatenate([q_measured_legs.reshape(4, 3), wheel_position.reshape(4, 1)], axis=1).ravel()
    finite = np.isfinite(q_lo) & np.isfinite(q_hi)
    mid = np.where(finite, 0.5 * (np.where(finite, q_lo, 0.0) + np.where(finite, q_hi, 0.0)), 0.0)
    q = np.clip(np.where(np.isfinite(q), q, mid), q_lo, q_hi)
    return np.concatenate([q, np.zeros(N_JOINTS)]), np.zeros(N_JOINTS)


class CommandArbiter(LeafSystem):
    """Chooses the joint command and latches faults (see the module docstring).

    Input ports:
      modified_command (ModifiedCommand layout): the user's behaviour, filtered.
      hold_joint_desired_state (32), hold_joint_feedforward_torque (16), hold_contact_schedule (8),
        hold_joint_gains (32: kp 16, kd 16)
      locomotion_joint_desired_state (32), locomotion_joint_feedforward_torque (16),
        locomotion_contact_schedule (8), locomotion_joint_gains (32): optional; unconnected means
        no locomotion controller.
      leg_joint_position (12), wheel_position (4): measured, for damping.
      fault_<block> (1) for every block given in `fault_sources` (unconnected: that block is not built).
    Output ports (from discrete state, updated at `rate_hz`, `offset_s` after the period start):
      joint_desired_state (32), joint_feedforward_torque (16), joint_gains (32): the chosen command,
        finite, in limits (damping: kp 0, the hold behaviour's kd).
      contact_schedule (8): the chosen controller's planned contacts (for the estimator, Eq. 4.8/4.9).
      controller_mode (1): index into MODES.
      faults (2 per block of `fault_table`): latched cause code (0 none) and the time it was latched.
    """

    def __init__(self, robot: RobotModel, fault_sources: dict[str, tuple[str, ...]], rate_hz: float,
                 offset_s: float, stand_up_s: float, handover_s: float = 0.25):
        super().__init__()
        lo, hi = robot.leg_position_limits
        self._q_lo = np.concatenate([lo, np.full((4, 1), -np.inf)], axis=1).ravel()
        self._q_hi = np.concatenate([hi, np.full((4, 1), np.inf)], axis=1).ravel()
        self._v_max, self._tau_max = robot.velocity_limits, robot.effort_limits
        self._stand_up_s, self._handover_s = stand_up_s, handover_s
        blocks = tuple(fault_sources) + tuple(b for b in COMMAND_SOURCES if b not in fault_sources)
        causes = tuple(tuple(fault_sources.get(b, ())) + (COMMAND_CAUSES if b in COMMAND_SOURCES else ())
                       for b in blocks)
        self.fault_table = FaultTable(blocks, causes)
        self._block_index = {b: i for i, b in enumerate(blocks)}
        self._n_own = {b: len(fault_sources.get(b, ())) for b in blocks}  # command causes follow the block's own
        self._cmd = self.DeclareVectorInputPort("modified_command", MODIFIED_COMMAND_SIZE)
        self._cand = {}
        for source in ("hold", "locomotion"):
            self._cand[source] = (
                self.DeclareVectorInputPort(f"{source}_joint_desired_state", 2 * N_JOINTS),
                self.DeclareVectorInputPort(f"{source}_joint_feedforward_torque", N_JOINTS),
                self.DeclareVectorInputPort(f"{source}_contact_schedule", CONTACT_SCHEDULE_SIZE),
                self.DeclareVectorInputPort(f"{source}_joint_gains", 2 * N_JOINTS))
        self._q_legs = self.DeclareVectorInputPort("leg_joint_position", 12)
        self._q_wheels = self.DeclareVectorInputPort("wheel_position", 4)
        self._fault_in = {b: self.DeclareVectorInputPort(f"fault_{b}", 1) for b in fault_sources}
        rest = np.concatenate([np.tile(robot.params.rest_pose, (4, 1)), np.zeros((4, 1))], axis=1).ravel()
        self._desired = self.DeclareDiscreteState(np.concatenate([rest, np.zeros(N_JOINTS)]))
        self._ff = self.DeclareDiscreteState(N_JOINTS)
        self._gains = self.DeclareDiscreteState(2 * N_JOINTS)
        all_contact = np.array([1.0] * 4 + [-1.0] * 4)
        self._schedule = self.DeclareDiscreteState(all_contact)
        self._mode = self.DeclareDiscreteState(1)
        self._entered = self.DeclareDiscreteState([np.inf])  # when locomotion was last entered, s
        self._faults = self.DeclareDiscreteState(FAULT_STRIDE * len(blocks))
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / rate_hz, offset_s, self._update)
        self._limits = tuple(np.ascontiguousarray(a, dtype=float) for a in (self._q_lo, self._q_hi, self._v_max,
                                                                              self._tau_max))
        ok = np.zeros(N_JOINTS)
        warm_up((check_command, (np.zeros(2 * N_JOINTS), ok, *self._limits, np.zeros(2 * N_JOINTS), *GAIN_MAX)))
        self.DeclareStateOutputPort("joint_desired_state", self._desired)
        self.DeclareStateOutputPort("joint_feedforward_torque", self._ff)
        self.DeclareStateOutputPort("joint_gains", self._gains)
        self.DeclareStateOutputPort("contact_schedule", self._schedule)
        self.DeclareStateOutputPort("controller_mode", self._mode)
        self.DeclareStateOutputPort("faults", self._faults)

    def _latch(self, faults: np.ndarray, block: str, code: int, t: float) -> bool:
        """Latches the block's first fault; True if this call latched one."""
        at = FAULT_STRIDE * self._block_index[block]
        if code > 0 and faults[at + FAULT_CODE] == 0:
            faults[at + FAULT_CODE], faults[at + FAULT_T] = code, t
            return True
        return False

    def _candidate(self, context: Context, source: str):
        ports = self._cand[source]
        if not ports[0].HasValue(context):
            return None
        return tuple(port.Eval(context) for port in ports)

    def _check(self, candidate: tuple[np.ndarray, ...]) -> int:
        """`check_command` of a candidate (desired, tau, schedule, gains)."""
        desired, tau, _, gains = candidate
        return int(check_command(desired, tau, *self._limits, gains, *GAIN_MAX))

    def _update(self, context: Context, state: DiscreteValues) -> None:
        t = context.get_time()
        faults = context.get_discrete_state(self._faults).get_value().copy()
        faults_changed = False
        for block, port in self._fault_in.items():
            if not port.HasValue(context):  # a block left out of this diagram reports nothing
                continue
            code = port.Eval(context)[0]
            faults_changed |= self._latch(faults, block, int(code) if math.isfinite(code) and code >= 0 else 1, t)
        latched = {b: int(faults[FAULT_STRIDE * i + FAULT_CODE]) for i, b in enumerate(self.fault_table.blocks)}
        loco = self._candidate(context, "locomotion")
        if loco is not None:
            code = self._check(loco)
            faults_changed |= self._latch(faults, "locomotion", code and self._n_own["locomotion"] + code, t)
            latched["locomotion"] = int(faults[FAULT_STRIDE * self._block_index["locomotion"] + FAULT_CODE])
        stood_up = t >= self._stand_up_s
        was_loco = context.get_discrete_state(self._mode).GetAtIndex(0) == 1
        entered = context.get_discrete_state(self._entered).GetAtIndex(0)
        to_loco = choose_mode(loco is not None, stood_up, latched, True) == 1  # whatever hold_ok is
        if to_loco and not was_loco:
            entered = t
        blending = self._handover_s > 0.0 and t - entered < self._handover_s
        # The hold command matters unless locomotion is chosen past the blend: only then is it left unread.
        hold, hold_code = None, 0
        if not to_loco or blending:
            hold = self._candidate(context, "hold")
            hold_code = self._check(hold)
            faults_changed |= self._latch(faults, "stand_hold", hold_code and self._n_own["stand_hold"] + hold_code, t)
        mode = 1 if to_loco else choose_mode(loco is not None, stood_up, latched, hold_code == 0)
        if mode == 1:
            desired, tau, schedule, gains = loco
            if blending and hold_code == 0:
                desired, tau, gains = blend((hold[0], hold[1], hold[3]), (loco[0], loco[1], loco[3]),
                                            (t - entered) / self._handover_s)
        elif mode == 0:
            desired, tau, schedule, gains = hold
        else:
            desired, tau = damping_command(self._q_legs.Eval(context), self._q_wheels.Eval(context),
                                           self._q_lo, self._q_hi)
            schedule = np.array([1.0] * 4 + [-1.0] * 4)
            kd = hold[3][N_JOINTS:]
            gains = np.concatenate([np.zeros(N_JOINTS), np.where(np.isfinite(kd), np.clip(kd, 0.0, GAIN_MAX[1]), 0.0)])
        # `state` holds a copy of the current values on entry (Drake's discrete update): the mode, the
        # entry time and the fault table change rarely, so they are written only when they do.
        state.set_value(self._desired, desired)
        state.set_value(self._ff, tau)
        state.set_value(self._gains, gains)
        state.set_value(self._schedule, schedule)
        if mode != context.get_discrete_state(self._mode).GetAtIndex(0):
            state.set_value(self._mode, [float(mode)])
        if entered != context.get_discrete_state(self._entered).GetAtIndex(0):
            state.set_value(self._entered, [entered])
        if faults_changed:
            state.set_value(self._faults, faults)
