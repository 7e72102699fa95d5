"""RobotHardware: the robot's drives and IMU as one Drake system with the simulated robot's ports.

The buses (python-can) and the IMU driver are resources handed in; everything that changes
during a run (sensor values, last-heard times, mode, faults, counters, loop timing) lives in
the Context. Start-up and shutdown are sequences outside the loop (`session.py`); the loop
itself is one periodic unrestricted update at the configured rate.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import can
import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem, State

from hybrid_drake.hardware.config import HardwareConfig
from hybrid_drake.hardware.protocols import odrive
from hybrid_drake.hardware.protocols.can_io import recv_batch
from hybrid_drake.hardware.protocols.imu import ImuDriver, ImuSample
from hybrid_drake.hardware.robot.drives import AxisStatus, Drives, Frame, JointReading
from hybrid_drake.hardware.robot.hardware_status import (
    AXIS_ERROR_NAMES,
    COUNTERS,
    HIST_BIN,
    HIST_BINS,
    C,
    Status,
    send_frames,
)
from hybrid_drake.hardware.robot.safety import (
    JointLimits,
    Mode,
    damping_command,
    deadline_step,
    measured_limit_causes,
    nonfinite_fields,
    silent_names,
    skipped_periods,
)
from hybrid_drake.hardware.robot.safety_kernels import (
    MEASUREMENT_NOT_FINITE,
    NOT_FINITE,
    fault_flags,
    limited_command,
    warm_up_safety,
)
from hybrid_drake.model.robot_interface import ROBOT_INPUTS, ROBOT_OUTPUTS

# The sensor outputs' discrete state groups: ROBOT_OUTPUTS in order, from group 0.
IMU_Q, IMU_W, IMU_A, LEG_Q, LEG_V, WHEEL_Q, WHEEL_V = (list(ROBOT_OUTPUTS).index(name) for name in (
    "imu_orientation", "imu_angular_velocity", "imu_linear_acceleration", "leg_joint_position",
    "leg_joint_velocity", "wheel_position", "wheel_velocity"))


class RobotHardware(LeafSystem):
    """The drives over CAN and the IMU, with the ports of the simulated robot.

    Input ports:
      joint_desired_state (32): desired joint positions (16) then velocities (16), leg-major.
      joint_feedforward_torque (16): N m, added to the drives' PD.
      joint_gains (32, optional): kp (16) then kd (16) the behaviour wants (the arbiter's), limited
        to the config's gains; unconnected: the config's gains. Legs: every frame carries them;
        wheels: kd is the ODrive's velocity gain, sent when it changes (the kp slot, the
        velocity integrator of stand/hold, is not carried: the ODrives run with none).
      estop (1, optional): > 0.5 latches the e-stop (damping, then out of motor mode).
    Output ports (state output ports, one discrete state group each, updated at `loop_rate_hz`):
      imu_orientation (4), imu_angular_velocity (3), imu_linear_acceleration (3),
      leg_joint_position (12), leg_joint_velocity (12), wheel_position (4), wheel_velocity (4).

    Every tick: read every bus and the IMU, run the watchdog (drives, IMU, loop deadline,
    measured limits, a non-finite command), then send one limited command frame per drive (or
    damping frames once a fault has latched). Mode RUN -> DAMPING on a fault, RUN -> SHUTDOWN on
    a request (e-stop); both -> OFF (every drive out of motor mode) after the damping time.
    The e-stop latches: the ODrives get their own Estop at once and no set-point after it.
    """

    def __init__(self, cfg: HardwareConfig, limits: JointLimits, buses: dict[str, can.BusABC], imu: ImuDriver,
                 clock: Callable[[], float] = time.perf_counter, chain_end_s: float | None = None,
                 cpu_clock: Callable[[], float] = time.thread_time):
        """`chain_end_s`: the offset after the controller's last stage of each period; an event
        there measures the period's computation (tick_timing): its span on the loop clock from
        this tick's start, and the loop thread's CPU time, which preemption does not inflate."""
        super().__init__()
        self.cfg, self.limits = cfg, limits
        self.drives = Drives(cfg, limits.v_max, limits.tau_max)
        self._buses, self._imu, self._clock, self._cpu = buses, imu, clock, cpu_clock
        self._period = 1.0 / cfg.loop_rate_hz
        self._names = [j.joint for j in cfg.joints] + ["imu"]
        self._leg = np.flatnonzero(~self.drives.is_wheel)
        self._wheel = np.flatnonzero(self.drives.is_wheel)
        self._leg_slot = {int(i): k for k, i in enumerate(self._leg)}
        self._wheel_slot = {int(i): k for k, i in enumerate(self._wheel)}
        # Where each joint's position and velocity sit among the sensor outputs: (group, group, slot).
        self._where: list[tuple[int, int, int]] = [(0, 0, 0)] * 16
        for i, k in self._leg_slot.items():
            self._where[i] = (LEG_Q, LEG_V, k)
        for i, k in self._wheel_slot.items():
            self._where[i] = (WHEEL_Q, WHEEL_V, k)
        # The safety kernels' constants and scratch (overwritten every tick: no state).
        self._v_limit = cfg.safety.velocity_margin * limits.v_max
        self._wheel_mask = self.drives.is_wheel.astype(float)
        self._no_gains = np.zeros(32)
        self._command_out = np.zeros((5, 16))
        self._silent, self._outside = np.zeros(len(self._names)), np.zeros(16)
        warm_up_safety(self._v_limit, *limits.command_bounds)
        self._desired = self.DeclareVectorInputPort("joint_desired_state", ROBOT_INPUTS["joint_desired_state"])
        self._ff = self.DeclareVectorInputPort("joint_feedforward_torque", ROBOT_INPUTS["joint_feedforward_torque"])
        self._gains = self.DeclareVectorInputPort("joint_gains", 32)
        self._estop = self.DeclareVectorInputPort("estop", 1)
        # One discrete state group per sensor output, groups 0..6 in ROBOT_OUTPUTS order: each
        # output port is its group (a state output port, no Python calc between the stages).
        for name, size in ROBOT_OUTPUTS.items():
            group = self.DeclareDiscreteState([1.0, 0.0, 0.0, 0.0] if name == "imu_orientation" else np.zeros(size))
            self.DeclareStateOutputPort(name, group)
        self._n_out = len(ROBOT_OUTPUTS)
        self._heard = self.DeclareDiscreteState(np.full(len(self._names), -np.inf))
        self._counters = self.DeclareDiscreteState(len(COUNTERS))
        self._hist = self.DeclareDiscreteState(HIST_BINS)
        self._tick_hist = self.DeclareDiscreteState(2 * HIST_BINS)  # span, then CPU
        self._status = self.DeclareAbstractState(AbstractValue.Make(Status()))
        self._counters_i, self._tick_hist_i = int(self._counters), int(self._tick_hist)
        self.DeclarePeriodicUnrestrictedUpdateEvent(self._period, 0.0, self._tick)
        self.chain_end_s = chain_end_s
        if chain_end_s is not None:
            if not 0.0 < chain_end_s < self._period:
                raise ValueError(f"chain_end_s must lie inside the period, got {chain_end_s}")
            # A discrete update: it only writes counters and histograms (no copy of Status).
            self.DeclarePeriodicDiscreteUpdateEvent(self._period, chain_end_s, self._chain_end)

    # --- set-up from the start-up sequence ---------------------------------------------------
    def set_initial_state(self, context: Context, readings: dict[int, JointReading], imu: ImuSample | None,
                          t0: float) -> None:
        """Measurements collected by the start-up sequence; the loop starts in RUN at t0."""
        sensors = self._sensor_values(context.get_mutable_discrete_state())
        heard = context.get_mutable_discrete_state(self._heard).get_mutable_value()
        for r in readings.values():
            self._store(sensors, r)
            heard[r.joint] = t0
        if imu is not None:
            self._store_imu(sensors, imu)
            heard[-1] = t0
        status = Status(mode=Mode.RUN, t_start=t0, wheel_kd_sent=tuple(self.limits.kd[self._wheel]))
        context.get_mutable_abstract_state(self._status).set_value(status)

    @property
    def buses(self) -> dict[str, can.BusABC]:
        """The buses this system reads and writes (the same dict the shutdown uses)."""
        return self._buses

    def status(self, context: Context) -> Status:
        return context.get_abstract_state(self._status).get_value()

    def counters(self, context: Context) -> dict[str, float]:
        v = context.get_discrete_state(self._counters).get_value()
        return {name: float(v[i]) for i, name in enumerate(COUNTERS)}

    def tick_histograms(self, context: Context) -> tuple[np.ndarray, np.ndarray]:
        v = context.get_discrete_state(self._tick_hist).get_value()
        return v[:HIST_BINS].copy(), v[HIST_BINS:].copy()

    def _chain_end(self, context: Context, discrete: DiscreteValues) -> None:
        st: Status = context.get_abstract_state(self._status).get_value()
        if st.mode is Mode.OFF or st.last_wall is None:
            return
        span, cpu = self._clock() - st.last_wall, self._cpu() - st.cpu_start
        cnt = discrete.get_mutable_vector(self._counters_i).get_mutable_value()
        hist = discrete.get_mutable_vector(self._tick_hist_i).get_mutable_value()
        cnt[C["tick_n"]] += 1
        cnt[C["tick_span_max"]] = max(cnt[C["tick_span_max"]], span)
        cnt[C["tick_cpu_max"]] = max(cnt[C["tick_cpu_max"]], cpu)
        hist[min(int(span / HIST_BIN), HIST_BINS - 1)] += 1
        hist[HIST_BINS + min(int(cpu / HIST_BIN), HIST_BINS - 1)] += 1
        rate = self.cfg.realtime_rate
        if rate > 0.0:
            if span > self._period / rate:  # an overrun: this tick's command goes out late
                cnt[C["overruns"]] += 1
                cnt[C["consecutive_late"]] += 1
            elif not cnt[C["started_late"]]:  # on time and done within its period
                cnt[C["consecutive_late"]] = 0

    def period_histogram(self, context: Context) -> np.ndarray:
        return context.get_discrete_state(self._hist).get_value().copy()

    def measured_leg_positions(self, context: Context) -> np.ndarray:
        return context.get_discrete_state(LEG_Q).get_value().copy()

    # --- the loop ----------------------------------------------------------------------------
    def _sensor_values(self, discrete: DiscreteValues) -> list[np.ndarray]:
        """The sensor groups' mutable values, in ROBOT_OUTPUTS order."""
        return [discrete.get_mutable_value(g) for g in range(self._n_out)]

    def _store(self, sensors: list[np.ndarray], r: JointReading) -> None:
        gq, gv, k = self._where[r.joint]
        sensors[gq][k] = r.position
        sensors[gv][k] = r.velocity

    @staticmethod
    def _store_imu(sensors: list[np.ndarray], s: ImuSample) -> None:
        sensors[IMU_Q][:] = s.orientation
        sensors[IMU_W][:] = s.angular_velocity
        sensors[IMU_A][:] = s.linear_acceleration

    def _begin_shutdown(self, st: Status, t: float, cause: str, estop: bool = False) -> None:
        if estop and not st.estop:
            st.estop = True
            if st.mode is Mode.DAMPING:  # already damping after a fault: still latch and name it
                st.fault(t, "RobotHardware", cause)
        if st.mode in (Mode.OFF, Mode.SHUTDOWN, Mode.DAMPING):
            return
        st.fault(t, "RobotHardware", cause)
        st.mode = Mode.SHUTDOWN
        st.shutdown_at = t + self.cfg.safety.shutdown_damping

    def _tick(self, context: Context, state: State) -> None:
        t = context.get_time()
        wall = self._clock()
        st: Status = state.get_mutable_abstract_state(self._status).get_mutable_value()
        st.cpu_start = self._cpu()
        sensors = self._sensor_values(state.get_mutable_discrete_state())
        heard = state.get_mutable_discrete_state(self._heard).get_mutable_value()
        cnt = state.get_mutable_discrete_state(self._counters).get_mutable_value()
        hist = state.get_mutable_discrete_state(self._hist).get_mutable_value()
        cnt[C["ticks"]] += 1
        self._timing(st, t, wall, cnt, hist)
        self._receive(st, t, sensors, heard, cnt)
        sample = self._imu.poll()
        if sample is not None:
            self._store_imu(sensors, sample)
            heard[-1] = t
            cnt[C["imu_samples"]] += 1

        q, v = self._measured(sensors)  # joint order; the sensors do not change below
        if self._estop.HasValue(context) and self._estop.Eval(context)[0] > 0.5:
            self._begin_shutdown(st, t, "e-stop", estop=True)
        self._check_faults(st, t, heard, q, v, cnt)
        frames = self._frames(context, st, t, q, cnt)
        sent, failed = send_frames(self._buses, frames)
        cnt[C["frames_sent"]] += sent
        cnt[C["send_errors"]] += failed

    def _check_faults(self, st: Status, t: float, heard: np.ndarray, q: np.ndarray, v: np.ndarray,
                      cnt: np.ndarray) -> None:
        """In RUN, the watchdog (silent drives or IMU, then the loop's deadlines) and the measured
        limits: the first that has something to say latches a fault (`_damp`)."""
        s = self.cfg.safety
        late = cnt[C["consecutive_late"]] >= s.max_missed_deadlines
        if st.mode is not Mode.RUN or not (fault_flags(
                t, heard, s.motor_timeout, s.imu_timeout, q, v, self.limits.q_lower, self.limits.q_upper,
                s.position_margin, self._v_limit, self._silent, self._outside) or late):
            return
        silent = silent_names(self._names, self._silent)
        if silent:
            self._damp(st, t, f"silent > {1e3 * s.motor_timeout:.0f} ms: {', '.join(silent)}")
        elif late:
            self._damp(st, t, f"loop missed {int(cnt[C['consecutive_late']])} deadlines in a row")
        else:
            causes = measured_limit_causes(self.limits, self._outside, q, v, s.velocity_margin)
            if causes:
                self._damp(st, t, "; ".join(causes))

    def _damp(self, st: Status, t: float, cause: str) -> None:
        """Latches a fault: damping from this tick on, out of motor mode after the damping time."""
        st.fault(t, "RobotHardware", cause)
        st.mode = Mode.DAMPING
        st.shutdown_at = t + self.cfg.safety.shutdown_damping

    def _timing(self, st: Status, t: float, wall: float, cnt: np.ndarray, hist: np.ndarray) -> None:
        if st.last_wall is not None:
            period = wall - st.last_wall
            cnt[C["period_n"]] += 1
            cnt[C["period_sum"]] += period
            cnt[C["period_sumsq"]] += period * period
            cnt[C["period_max"]] = max(cnt[C["period_max"]], period)
            hist[min(int(period / HIST_BIN), HIST_BINS - 1)] += 1
        st.last_wall = wall
        if st.wall_start is None:
            st.wall_start, st.t_start = wall, t
        rate = self.cfg.realtime_rate
        if rate > 0.0:
            slot = self._period / rate  # a period on the loop clock
            lateness = wall - (st.wall_start + (t - st.t_start) / rate)
            missed, n = deadline_step(lateness, slot, self.cfg.safety.deadline_slack,
                                      int(cnt[C["consecutive_late"]]))
            cnt[C["deadline_misses"]] += missed
            cnt[C["started_late"]] = missed > 0
            if self.chain_end_s is None and missed == 0:
                n = 0  # no end-of-tick event to say whether the tick overran: an on-time start ends the streak
            cnt[C["consecutive_late"]] = n
            # Drop the missed slots: the next tick waits for the next slot (the monitor paces on
            # this schedule) instead of the loop running late ticks back to back to catch up.
            if missed:
                st.wall_start += skipped_periods(lateness, slot) * slot

    def _receive(self, st: Status, t: float, sensors: list[np.ndarray], heard: np.ndarray, cnt: np.ndarray) -> None:
        batches = [(name, recv_batch(bus)) for name, bus in self._buses.items()]
        n = sum(len(frames) for _, frames in batches)
        if n == 0:
            return
        cnt[C["frames_received"]] += n
        joints, q, v, statuses, malformed = self.drives.decode_all(batches)
        cnt[C["malformed"]] += malformed
        if joints:
            where = self._where
            for i, qi, vi in zip(joints, q, v, strict=True):
                gq, gv, k = where[i]
                sensors[gq][k] = qi
                sensors[gv][k] = vi
            heard[joints] = t
        for a in statuses:
            self._axis_status(st, t, a)

    def _axis_status(self, st: Status, t: float, a: AxisStatus) -> None:
        joint = self._names[a.joint]
        if a.axis_error and st.mode in (Mode.RUN, Mode.DAMPING):
            if st.mode is Mode.RUN:
                names = [n for bit, n in AXIS_ERROR_NAMES.items() if a.axis_error & bit]
                self._damp(st, t, f"{joint}: ODrive axis error 0x{a.axis_error:X}"
                                  + (f" ({', '.join(names)})" if names else ""))
        elif a.axis_state != odrive.AxisState.CLOSED_LOOP_CONTROL and st.mode is Mode.RUN:
            self._damp(st, t, f"{joint}: ODrive axis left closed loop (state {a.axis_state})")

    def _measured(self, sensors: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        q, v = np.zeros(16), np.zeros(16)
        q[self._leg] = sensors[LEG_Q]
        v[self._leg] = sensors[LEG_V]
        q[self._wheel] = sensors[WHEEL_Q]
        v[self._wheel] = sensors[WHEEL_V]
        return q, v

    def _frames(self, context: Context, st: Status, t: float, q_meas: np.ndarray, cnt: np.ndarray) -> list[Frame]:
        if st.mode is Mode.OFF:
            return []
        if st.mode is not Mode.RUN and t >= st.shutdown_at - 1e-9:
            st.mode = Mode.OFF
            return self.drives.exit_frames(estop=st.estop)
        # At the first tick the controller (publishing from its state) has not run yet: damping.
        if st.mode is Mode.RUN and t >= st.t_start + 0.5 * self._period:
            cmd = self._limited_command(context, st, t, q_meas, cnt)
            if cmd is not None:
                out, clamped = self.drives.command_frames(*cmd)
                cnt[C["protocol_clamps"]] += clamped
                return self._wheel_gain_changes(st, cmd[4]) + out
        frames: list[Frame] = []
        if st.mode is not Mode.RUN:
            if st.estop and not st.estop_sent:
                st.estop_sent = True
                frames += self.drives.estop_frames()
            if not st.wheel_gains_damped and not st.estop:
                st.wheel_gains_damped = True
                for i in self._wheel:
                    frames += self.drives.wheel_gain_frames(int(i), float(self.limits.damping_kd[i]))
        out, clamped = self.drives.command_frames(*damping_command(self.limits, q_meas))
        cnt[C["protocol_clamps"]] += clamped
        if st.estop:  # the wheels are in their own stop: no more set-points for them
            out = [f for i, f in enumerate(out) if not self.drives.is_wheel[i]]
        return frames + out

    def _wheel_gain_changes(self, st: Status, kd: np.ndarray) -> list[Frame]:
        """Set_Vel_Gains to the wheels whose commanded velocity gain differs from the one sent."""
        frames: list[Frame] = []
        for k, i in enumerate(self._wheel):
            if abs(kd[i] - st.wheel_kd_sent[k]) > 1e-9:
                frames += self.drives.wheel_gain_frames(int(i), float(kd[i]))
        if frames:
            st.wheel_kd_sent = tuple(kd[self._wheel])
        return frames

    def _limited_command(self, context: Context, st: Status, t: float, q_meas: np.ndarray,
                         cnt: np.ndarray) -> tuple[np.ndarray, ...] | None:
        """The controller's command, limited; None (and a latched fault) if any value is not finite."""
        desired = self._desired.Eval(context)
        ff = self._ff.Eval(context)
        has_gains = self._gains.HasValue(context)
        lo, hi = self.limits.command_bounds
        out = self._command_out
        gains = self._gains.Eval(context) if has_gains else self._no_gains
        n = limited_command(desired, ff, gains, has_gains, q_meas, self._wheel_mask,
                            self.cfg.safety.max_position_error, self.limits.kp, self.limits.kd, lo, hi, out)
        if n == NOT_FINITE:  # out marks the values: damp instead of clamping NaN to a limit's edge
            values = np.array([desired[:16], desired[16:32], ff, gains[:16], gains[16:]])
            bad = nonfinite_fields(self._names, out, values)
            more = f" (+{len(bad) - 3} more)" if len(bad) > 3 else ""
            self._damp(st, t, f"non-finite command: {', '.join(bad[:3])}{more}")
            return None
        if n == MEASUREMENT_NOT_FINITE:
            legs = [self._names[i] for i in self._leg if not np.isfinite(q_meas[i])]
            raise ValueError(f"non-finite measured position of {', '.join(legs)}: no command to track it")
        cnt[C["limit_clamps"]] += n
        return tuple(out)
