"""WBIC (3.2.1, 5.5) and wheel controller (5.6): Jacobians against finite differences and the
analytic kinematics of Eq. 4.4/4.6, the projections' defining properties, statics, the QP's
constraints, wheel signs against pinocchio, and the LeafSystems in a small diagram."""

from __future__ import annotations

import math
import unittest

import numpy as np
import pinocchio as pin
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from hybrid_drake.config.locomotion_config import WbicConfig
from hybrid_drake.control.wbic import WbicSolver
from hybrid_drake.control.wbic_system import FAULT_CAUSES, Wbic
from hybrid_drake.control.wheel_controller import WheelController
from hybrid_drake.model import kinematics
from hybrid_drake.model.contact_velocity import rolling_radius
from hybrid_drake.model.estimated_state import QUATERNION, RPY, initial_estimate
from hybrid_drake.model.plan_ports import WBIC_COMMAND_SIZE, WBIC_FORCES, BodyPlan, FeetPlan
from hybrid_drake.model.robot_interface import N_JOINTS
from hybrid_drake.model.robot_model import RobotModel

N = 3  # horizon of the packed plans in these tests


def standing(robot: RobotModel, solver: WbicSolver):
    """(est, q_leg, q, v) of the robot standing still at the default height, wheels on z = 0."""
    h = robot.params.default_height
    q_leg = kinematics.inverse_kinematics(robot.leg_geometry, robot.default_stance(h))[0].ravel()
    est = initial_estimate()
    est[2] = h
    q, v = solver.wb.configuration(est, q_leg, np.zeros(12), np.zeros(4))
    return est, q_leg, q, v


def moving(solver: WbicSolver, seed: int = 0):
    """A tilted, moving configuration for the Jacobian tests (pinocchio q, v)."""
    rng = np.random.default_rng(seed)
    wb = solver.wb
    q = pin.neutral(wb.model)
    q[0:3] = [0.1, -0.2, 0.3]
    q[3:7] = pin.Quaternion(pin.rpy.rpyToMatrix(0.15, -0.1, 0.7)).coeffs()
    q[wb.q_leg] = np.tile([0.1, -0.8, 1.6], 4) + rng.uniform(-0.2, 0.2, 12)
    for i in wb.q_wheel:
        a = rng.uniform(-3, 3)
        q[i], q[i + 1] = math.cos(a), math.sin(a)
    v = rng.uniform(-1.0, 1.0, wb.nv)
    v[wb.v_wheel] *= 10.0
    return q, v


class WbicFixture(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.robot = RobotModel.load("wheeled_mini_cheetah")
        cls.cfg = WbicConfig()
        cls.solver = WbicSolver(cls.robot, cls.cfg)


class TestJacobians(WbicFixture):
    def test_contact_jacobian_is_the_material_point_velocity(self):
        """J_c v = d/dt of the tire point that sits at p_cp now (central differences)."""
        wb = self.solver.wb
        q, v = moving(self.solver)
        wb.update(q, v)
        eps = 1e-6
        for i in range(4):
            Jc, _ = wb.contact_jacobian(i)
            M = wb.data.oMf[wb.f_wheel[i]]
            local = M.actInv(wb.contact_point(i))  # that material point in the wheel frame
            pts = []
            for s in (eps, -eps):
                qs = pin.integrate(wb.model, q, s * v)
                pin.framesForwardKinematics(wb.model, wb.data, qs)
                pts.append(wb.data.oMf[wb.f_wheel[i]].act(local))
            wb.update(q, v)
            np.testing.assert_allclose(Jc @ v, (pts[0] - pts[1]) / (2 * eps), atol=1e-6)

    def test_foot_jacobian_and_drifts_against_finite_differences(self):
        wb = self.solver.wb
        q, v = moving(self.solver, seed=1)
        eps = 1e-6
        plus, minus = pin.integrate(wb.model, q, eps * v), pin.integrate(wb.model, q, -eps * v)
        wb.update(plus, v)
        p_p = [wb.contact_point(i).copy() for i in range(4)]
        Jf_p = [wb.foot_jacobian(i)[0].copy() for i in range(4)]
        Jc_p = [wb.contact_jacobian(i)[0].copy() for i in range(4)]
        wb.update(minus, v)
        p_m = [wb.contact_point(i).copy() for i in range(4)]
        Jf_m = [wb.foot_jacobian(i)[0].copy() for i in range(4)]
        Jc_m = [wb.contact_jacobian(i)[0].copy() for i in range(4)]
        wb.update(q, v)
        for i in range(4):
            Jf, df = wb.foot_jacobian(i)
            Jc, dc = wb.contact_jacobian(i)
            np.testing.assert_allclose(Jf @ v, (p_p[i] - p_m[i]) / (2 * eps), atol=1e-6)
            np.testing.assert_allclose(df, (Jf_p[i] - Jf_m[i]) @ v / (2 * eps), atol=1e-4)
            # The contact drift: the rate of J_c at the moving contact point (the rolling constraint's).
            np.testing.assert_allclose(dc, (Jc_p[i] - Jc_m[i]) @ v / (2 * eps), atol=1e-4)

    def test_foot_point_matches_the_analytic_kinematics(self):
        """p_cp and the leg columns of its Jacobian are Eq. 4.4 / 4.6 (kinematics.py) rotated into G."""
        wb, geom = self.solver.wb, self.robot.leg_geometry
        q, v = moving(self.solver, seed=2)
        wb.update(q, v)
        q_leg = q[wb.q_leg].reshape(4, 3)
        p_hip = geom.hip_offsets + kinematics.touchdown_point(geom, q_leg)
        J_hip = kinematics.jacobian(geom, q_leg)
        for i in range(4):
            np.testing.assert_allclose(wb.R.T @ (wb.contact_point(i) - wb.p_base), p_hip[i], atol=1e-12)
            Jf, _ = wb.foot_jacobian(i)
            np.testing.assert_allclose(wb.R.T @ Jf[:, wb.v_leg[3 * i:3 * i + 3]], J_hip[i], atol=1e-12)
            self.assertTrue(np.all(Jf[:, wb.v_wheel] == 0.0))  # a leg point: the wheel does not move it

    def test_wheel_column_rolls_with_the_rolling_radius(self):
        """Level body: a positive wheel rate moves the tire's contact point by +r_eff along x (so rolling
        forward is a negative rate), r_eff = contact_velocity.rolling_radius."""
        wb, geom = self.solver.wb, self.robot.leg_geometry
        _, q_leg, q, v = standing(self.robot, self.solver)
        q[wb.q_leg[0]] = 0.2  # tilt one wheel by its abad
        wb.update(q, v)
        r_eff = rolling_radius(geom, q[wb.q_leg[0::3]], 0.0)
        for i in range(4):
            col = wb.contact_jacobian(i)[0][:, wb.v_wheel[i]]
            np.testing.assert_allclose(col, [r_eff[i], 0.0, 0.0], atol=1e-12)


class TestProjections(WbicFixture):
    def test_lower_priority_tasks_do_not_disturb_higher_ones(self):
        s, wb = self.solver, self.solver.wb
        q, v = moving(self.solver, seed=4)
        wb.update(q, v)
        contact = np.array([1.0, 0.0, 0.0, 1.0])
        rng = np.random.default_rng(5)
        x_cmd = rng.normal(size=18) * 0.1
        feet = rng.normal(size=(3, 4, 3)) * 0.1
        self.assertEqual(s.stack(v, contact, x_cmd, *feet, 0), 3)  # orientation, position, swing feet (one task)
        b = s.bounds
        J_task = [s.T[0][b[t]:b[t + 1]].copy() for t in range(3)]
        err0, drift0, acc0 = (s.T[i][b[0]:b[1]].copy() for i in (2, 1, 4))
        parts = [wb.contact_jacobian(i) for i in (0, 3)]
        Jc, dc = np.vstack([p[0] for p in parts]), np.concatenate([p[1] for p in parts])
        f = np.zeros((4, 3))

        def passes(n_tasks: int) -> tuple[np.ndarray, ...]:
            """The passes over the first n_tasks tasks: (delta_q, qdot, qddot), copies."""
            self.assertEqual(s.passes(contact, f, n_tasks), 2)
            return s.dq.copy(), s.qd_cmd.copy(), s.qdd.copy()

        (dq1, qd1, a1), (_, _, a2), (dq3, qd3, a3) = passes(1), passes(2), passes(3)
        np.testing.assert_allclose(J_task[0] @ (dq3 - dq1), 0.0, atol=1e-9)
        np.testing.assert_allclose(J_task[0] @ (qd3 - qd1), 0.0, atol=1e-9)
        np.testing.assert_allclose(Jc @ dq3, 0.0, atol=1e-9)  # the contacts stay put (N_0, Eq. 3.16)
        np.testing.assert_allclose(J_task[0] @ dq1, err0, atol=1e-9)  # the top task is met
        np.testing.assert_allclose(J_task[0] @ (a3 - a1), 0.0, atol=1e-8)
        np.testing.assert_allclose(J_task[1] @ (a3 - a2), 0.0, atol=1e-8)
        np.testing.assert_allclose(Jc @ a3, -dc, atol=1e-8)  # Eq. 3.17: contact accelerations consistent
        np.testing.assert_allclose(J_task[0] @ a1 + drift0, acc0, atol=1e-8)


class TestStatics(WbicFixture):
    def _stand(self, forces):
        est, q_leg, q, v = standing(self.robot, self.solver)
        x_cmd = np.zeros(18)
        x_cmd[5] = est[2]
        feet = np.zeros((4, 3))
        return q, v, self.solver.solve(q, v, np.ones(4), x_cmd, feet, feet, feet, forces)

    def test_balanced_forces_give_the_static_torques(self):
        """Standing still with statically balanced MPC forces: the QP keeps them and Eq. 3.20 is
        tau = g(q) - J_c^T f for the legs, zero on the base."""
        wb = self.solver.wb
        _, q_leg, q, v = standing(self.robot, self.solver)
        wb.update(q, v)
        Jc = np.vstack([wb.contact_jacobian(i)[0] for i in range(4)])
        g = pin.computeGeneralizedGravity(wb.model, wb.model.createData(), q)
        f_static = np.linalg.lstsq(Jc[:, :6].T, g[:6], rcond=None)[0]  # base rows balanced
        q, v, r = self._stand(f_static.reshape(4, 3))
        self.assertTrue(r.qp_ok)
        np.testing.assert_allclose(r.forces.ravel(), f_static, atol=1e-3)
        np.testing.assert_allclose(r.tau[:6], 0.0, atol=1e-9)
        np.testing.assert_allclose(r.tau_leg, (g - Jc.T @ f_static)[wb.v_leg], atol=2e-3)
        # ... which, leg by leg, is -J^T f of Eq. 4.6 plus the leg's own weight.
        J_hip = kinematics.jacobian(self.robot.leg_geometry, q_leg.reshape(4, 3))
        for i in range(4):
            tau_leg = -J_hip[i].T @ f_static[3 * i:3 * i + 3] + g[wb.v_leg[3 * i:3 * i + 3]]
            np.testing.assert_allclose(r.tau_leg[3 * i:3 * i + 3], tau_leg, atol=2e-3)
        np.testing.assert_allclose(r.q_leg, q_leg, atol=1e-9)
        np.testing.assert_allclose(r.qd_leg, 0.0, atol=1e-9)

    def test_quarter_weight_forces_keep_the_base_rows(self):
        mg = self.robot.total_mass * 9.81
        q, v, r = self._stand(np.tile([0.0, 0.0, mg / 4], (4, 1)))
        self.assertTrue(r.qp_ok)
        wb = self.solver.wb
        Jc = np.vstack([wb.contact_jacobian(i)[0] for i in range(4)])
        base = (wb.M @ r.qdd + wb.h - Jc.T @ r.forces.ravel())[:6]
        np.testing.assert_allclose(base, 0.0, atol=1e-9)  # the floating-base rows of Eq. 3.11 hold
        self.assertAlmostEqual(r.forces[:, 2].sum(), mg, delta=0.02 * mg)

    def test_qp_keeps_forces_in_the_friction_pyramid(self):
        mg = self.robot.total_mass * 9.81
        f = np.tile([0.0, 0.0, mg / 4], (4, 1))
        f[0] = [25.0, 0.0, 20.0]  # outside mu = 0.4
        f[1] = [0.0, -30.0, 5.0]
        f[2] = [0.0, 0.0, 200.0]  # above f_max
        _, _, r = self._stand(f)
        self.assertTrue(r.qp_ok)
        tol = 1e-3 * mg
        fx, fy, fz = r.forces.T
        self.assertTrue(np.all(np.abs(fx) <= self.cfg.mu * fz + tol), r.forces)
        self.assertTrue(np.all(np.abs(fy) <= self.cfg.mu * fz + tol), r.forces)
        self.assertTrue(np.all((fz >= -tol) & (fz <= self.cfg.f_max + tol)), r.forces)


class TestWheelController(WbicFixture):
    """The wheel controller's kernel (Eq. 5.53, 5.54, without the damping feed-forward) against
    pinocchio's contact Jacobian of the WBIC model."""

    @classmethod
    def setUpClass(cls):
        super().setUpClass()
        cls.wheels = WheelController(cls.robot, N, 500.0, damping_feedforward=False)

    def _command(self, forces: np.ndarray, v_feet: np.ndarray, q_leg: np.ndarray, yaw: float = 0.0,
                 roll: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """(wheel torques, wheel rates) for forces and foot velocities (4, 3) in G, a body at yaw, roll."""
        est = initial_estimate()
        est[QUATERNION] = pin.Quaternion(pin.rpy.rpyToMatrix(roll, 0.0, yaw)).coeffs()[[3, 0, 1, 2]]
        est[RPY.start] = roll  # the estimate's roll sets the rolling radius's tilt
        cmd = np.zeros(WBIC_COMMAND_SIZE)
        cmd[WBIC_FORCES:] = forces.ravel()
        desired, tau, _ = self.wheels.command(cmd, v_feet.ravel(), est, q_leg, np.zeros(4), np.zeros(4))
        return tau[3::4].copy(), desired[N_JOINTS + 3::4].copy()

    def test_forward_force_torque_sign_matches_eq_3_20(self):
        """Eq. 5.53 against pinocchio: the wheel row of Eq. 3.20 for a static stance is -(J_c^T f)_wheel."""
        wb = self.solver.wb
        _, q_leg, q, v = standing(self.robot, self.solver)
        q_leg = q_leg.copy()
        q_leg[0::3] = [0.1, -0.05, 0.0, 0.2]
        q[wb.q_leg] = q_leg
        wb.update(q, v)
        forces = np.tile([10.0, 2.0, 30.0], (4, 1))  # forward push from the ground
        tau, _ = self._command(forces, np.zeros((4, 3)), q_leg)
        self.assertTrue(np.all(tau < 0.0))
        for i in range(4):
            Jc, _ = wb.contact_jacobian(i)
            self.assertAlmostEqual(tau[i], -(Jc.T @ forces[i])[wb.v_wheel[i]], places=12)
        yawed = pin.rpy.rpyToMatrix(0.0, 0.0, 0.5)
        np.testing.assert_allclose(self._command(forces @ yawed.T, np.zeros((4, 3)), q_leg, yaw=0.5)[0], tau,
                                   atol=1e-12)

    def test_foot_velocity_gives_minus_v_over_r_eff(self):
        geom, wb = self.robot.leg_geometry, self.solver.wb
        _, q_leg, q, v = standing(self.robot, self.solver)
        q1, roll = np.array([0.0, 0.1, -0.1, 0.2]), 0.05
        tilted = q_leg.copy()
        tilted[0::3] = q1
        v_feet = np.tile([1.0, 0.3, 0.0], (4, 1))
        R = pin.rpy.rpyToMatrix(roll, 0.0, 0.0)
        _, rates = self._command(np.zeros((4, 3)), v_feet @ R.T, tilted, roll=roll)  # (1, 0.3, 0) in B
        np.testing.assert_allclose(rates, -1.0 / rolling_radius(geom, q1, roll), rtol=1e-12)
        # Rolling check in pinocchio: the body at 1 m/s with these rates leaves the tire's contact still.
        v[0] = 1.0
        v[wb.v_wheel] = self._command(np.zeros((4, 3)), v_feet, q_leg)[1]
        wb.update(q, v)
        for i in range(4):
            self.assertAlmostEqual(float(wb.contact_jacobian(i)[0][0] @ v), 0.0, places=12)


def constant(builder, value, name):
    src = builder.AddSystem(ConstantVectorSource(np.asarray(value, dtype=float)))
    src.set_name(name)
    return src.get_output_port()


class TestLeafSystems(WbicFixture):
    def _diagram(self):
        robot = self.robot
        est, q_leg, _, _ = standing(robot, self.solver)
        self.solver.wb.update(*self.solver.wb.configuration(est, q_leg, np.zeros(12), np.zeros(4)))
        feet_p = np.array([self.solver.wb.contact_point(i) for i in range(4)])
        x_cmd = np.zeros(18)
        x_cmd[5], x_cmd[9] = est[2], 0.2  # drive forward at 0.2 m/s
        body = BodyPlan(np.zeros((N, 12)), np.ones((N, 4)), 0.04, x_cmd, np.array([0.2, 0, 0]), np.zeros(3),
                        np.zeros(3), np.zeros(3), np.array([1.0, 0.0, 0.0, 1.0]), np.zeros(4), np.full(4, 0.2),
                        np.full(4, 0.2)).pack()
        v_cmd = np.tile([0.2, 0.0, 0.0], (4, 1))
        feet = FeetPlan(np.zeros((N, 4, 3)), feet_p, v_cmd, np.zeros((4, 3)), np.full(4, 0.06)).pack()
        mg = robot.total_mass * 9.81
        mpc = np.concatenate([np.tile([0.0, 0.0, mg / 2], 4) * np.repeat([1, 0, 0, 1], 3), [1.0]])
        b = DiagramBuilder()
        wbic = b.AddSystem(Wbic(robot, self.cfg, N, 500.0, offset_s=1e-4))
        wheel = b.AddSystem(WheelController(robot, N, 500.0, offset_s=2e-4))
        values = {"body_plan": body, "feet_plan": feet, "mpc_forces": mpc, "estimated_state": est,
                  "leg_joint_position": q_leg, "leg_joint_velocity": np.zeros(12), "wheel_velocity": np.zeros(4),
                  "wheel_position": np.zeros(4)}
        for name, value in values.items():
            port = constant(b, value, name)
            for sys in (wbic, wheel):
                if sys.HasInputPort(name):
                    b.Connect(port, sys.GetInputPort(name))
        b.Connect(wbic.GetOutputPort("wbic_command"), wheel.GetInputPort("wbic_command"))
        for name in ("wbic_command", "fault"):
            b.ExportOutput(wbic.GetOutputPort(name), name)
        for name in ("joint_desired_state", "joint_feedforward_torque"):
            b.ExportOutput(wheel.GetOutputPort(name), name)
        return b.Build(), wbic

    def _run(self, ticks: int = 10):
        diagram, wbic = self._diagram()
        sim = Simulator(diagram)
        sim.AdvanceTo(ticks * 0.002 + 1e-3)
        ctx = sim.get_context()
        out = {n: diagram.GetOutputPort(n).Eval(ctx).copy() for n in
               ("wbic_command", "fault", "joint_desired_state", "joint_feedforward_torque")}
        return out, wbic.timing_ms(wbic.GetMyContextFromRoot(ctx))

    def test_a_few_ticks_are_finite_and_deterministic(self):
        a, timing = self._run()
        b, _ = self._run()
        for name, value in a.items():
            self.assertTrue(np.all(np.isfinite(value)), name)
            np.testing.assert_array_equal(value, b[name], err_msg=name)
        self.assertEqual(a["fault"][0], 0.0)
        self.assertIsNotNone(timing[0])
        lim = self.robot.effort_limits
        self.assertTrue(np.all(np.abs(a["joint_feedforward_torque"]) <= lim))
        wheel_rate = a["joint_desired_state"][16 + 3::4]
        self.assertTrue(np.all(wheel_rate < 0.0))  # driving forward: negative wheel rates
        self.assertTrue(np.all(np.diff(a["joint_desired_state"][3:16:4]) == 0.0))
        self.assertLess(a["joint_desired_state"][3], 0.0)  # the integrated wheel angle follows the rate

    def test_tick_histogram_counts_every_tick_in_discrete_state(self):
        diagram, wbic = self._diagram()
        sim = Simulator(diagram)
        sim.AdvanceTo(10 * 0.002 + 1e-3)  # ticks at 0.1 ms + 2 ms k, k = 0..10
        hist = wbic.GetMyContextFromRoot(sim.get_context()).get_discrete_state(wbic._timing).get_value()
        self.assertEqual(hist.sum(), 11.0)

    def test_non_finite_input_keeps_the_last_command_and_reports(self):
        diagram, wbic = self._diagram()
        ctx = wbic.CreateDefaultContext()
        args = [np.zeros(wbic.get_input_port(i).size()) for i in range(wbic.num_input_ports())]
        args[0][0] = np.nan
        out, code = wbic.compute(*args)
        self.assertIsNone(out)
        self.assertEqual(FAULT_CAUSES[int(code) - 1], "non_finite")
        self.assertIsNotNone(ctx)

    def test_qp_failure_falls_back_to_the_mpc_forces(self):
        solver = WbicSolver(self.robot, WbicConfig(qp_max_iter=10, qp_eps=1e-9))
        _, _, q, v = standing(self.robot, solver)
        f = np.tile([0.0, 0.0, self.robot.total_mass * 9.81 / 4], (4, 1))
        x_cmd = np.zeros(18)
        x_cmd[5] = self.robot.params.default_height
        z = np.zeros((4, 3))
        r = solver.solve(q, v, np.ones(4), x_cmd, z, z, z, f)
        self.assertFalse(r.qp_ok)
        np.testing.assert_array_equal(r.forces, f)
        self.assertTrue(np.all(np.isfinite(r.tau)))


class TestConfig(unittest.TestCase):
    def test_defaults_pass_and_nan_fails(self):
        self.assertEqual(WbicConfig().check(), [])
        self.assertIn("mu", [k for k, _ in WbicConfig(mu=float("nan")).check()])
        self.assertIn("kp_foot", [k for k, _ in WbicConfig(kp_foot=[1.0, float("nan"), 1.0]).check()])


if __name__ == "__main__":
    unittest.main()
