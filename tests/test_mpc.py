"""MPC of thesis 5.4: the whole-body model against a hand sum of the URDF's links, the condensed QP
against the uncondensed (states as variables) QP and the unconstrained optimum of Eq. 3.10, physical
checks of the solution, the fallback, and the LeafSystem. (The kernels one by one: test_mpc_kernels.py.)"""

from __future__ import annotations

import unittest
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
from pydrake.solvers import ClarabelSolver, MathematicalProgram, SolverOptions
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from hybrid_drake.config.locomotion_config import MpcConfig
from hybrid_drake.control import mpc_kernels as mk
from hybrid_drake.control.mpc import (
    FAULT_CAUSES,
    ContactMass,
    MpcSolution,
    MpcSolver,
    initial_state,
    select_output,
)
from hybrid_drake.control.mpc_system import Mpc
from hybrid_drake.control.mpc_whole_body import WholeBodyKernel
from hybrid_drake.model import estimated_state as es
from hybrid_drake.model import kinematics as kin
from hybrid_drake.model.plan_ports import BodyPlan, FeetPlan
from hybrid_drake.model.robot_model import RobotModel
from hybrid_drake.model.rotations import rotation_rpy_batch as rotation_rpy

ROBOT = RobotModel.load("wheeled_mini_cheetah")
N, DT, HEIGHT = 10, 0.04, 0.3
TRIGHT = MpcConfig(osqp_eps_abs=1e-8, osqp_eps_rel=1e-8, osqp_max_iter=100000)


def trot_schedule(n: int, shift: int = 0) -> np.ndarray:
    """S_ref of a trot with one cycle in the horizon: FR+HL, then FL+HR."""
    first = ((np.arange(n) + shift) % n) < n // 2
    return np.stack([first, ~first, ~first, first], axis=1).astype(float)


def plan(speed: float = 0.0, yaw_rate: float = 0.0, n: int = N) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x0 (13), X_ref (n, 12), P_ref (n, 4, 3)): level body at HEIGHT moving at `speed` along x, feet
    under the hips sliding back with the body (stance) as the planners would do it."""
    t = DT * np.arange(1, n + 1)
    x_ref = np.zeros((n, 12))
    x_ref[:, 2] = yaw_rate * t
    x_ref[:, 3] = speed * t
    x_ref[:, 5] = HEIGHT
    x_ref[:, 8] = yaw_rate
    x_ref[:, 9] = speed
    feet = ROBOT.default_stance(HEIGHT) + ROBOT.leg_geometry.hip_offsets
    p_ref = np.repeat(feet[None], n, axis=0)
    p_ref[:, :, 0] -= speed * (t[:, None] - t.mean())
    x0 = initial_state(np.zeros(3), np.array([0.0, 0.0, HEIGHT]), np.array([0.0, 0.0, yaw_rate]),
                       np.array([speed, 0.0, 0.0]), 0.0)
    return x0, x_ref, p_ref


class WholeBodyTest(unittest.TestCase):
    """5.4.1 against the URDF links summed by hand with the parallel-axis theorem."""

    @staticmethod
    def hand_sum(q_legs: np.ndarray, contact: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        """Mass, CoM and inertia about the CoM in B from the URDF XML's <inertial> tags and the link
        poses of pinocchio's forward kinematics (base at identity): no composite algorithm involved."""
        model = ROBOT.pin_model
        data = model.createData()
        q = pin.neutral(model)
        for i, name in enumerate(ROBOT.leg_joint_names):
            q[model.joints[model.getJointId(name)].idx_q] = q_legs.ravel()[i]
        pin.forwardKinematics(model, data, q)
        root = ET.parse(ROBOT.urdf_path).getroot()
        parent_joint = {j.find("child").get("link"): j.get("name") for j in root.findall("joint")}
        skip = {f"{leg}_wheel" for leg, c in zip(ROBOT.legs, contact, strict=True) if c}
        masses, coms, inertias = [], [], []
        for link in root.findall("link"):
            inertial = link.find("inertial")
            joint = parent_joint.get(link.get("name"), "root_joint")
            if inertial is None or joint in skip:
                continue
            assert inertial.find("origin").get("rpy") in (None, "0 0 0")
            pose = data.oMi[model.getJointId(joint)]
            xyz = np.array(inertial.find("origin").get("xyz").split(), dtype=float)
            a = {k: float(v) for k, v in inertial.find("inertia").attrib.items()}
            local = np.array([[a["ixx"], a["ixy"], a["ixz"]], [a["ixy"], a["iyy"], a["iyz"]],
                              [a["ixz"], a["iyz"], a["izz"]]])
            masses.append(float(inertial.find("mass").get("value")))
            coms.append(pose.rotation @ xyz + pose.translation)
            inertias.append(pose.rotation @ local @ pose.rotation.T)
        m = sum(masses)
        com = sum(mi * ci for mi, ci in zip(masses, coms, strict=True)) / m
        inertia = sum(ii + mi * (np.dot(c - com, c - com) * np.eye(3) - np.outer(c - com, c - com))
                      for mi, c, ii in zip(masses, coms, inertias, strict=True))
        return m, com, inertia

    def test_against_hand_sum_and_wheel_masses(self):
        rng = np.random.default_rng(3)
        wb = WholeBodyKernel(ROBOT)
        theta = rng.uniform(-0.3, 0.3, (N, 3))
        feet_B = ROBOT.default_stance(HEIGHT) + ROBOT.leg_geometry.hip_offsets
        feet_B = feet_B[None] + rng.uniform(-0.06, 0.06, (N, 4, 3))
        p_ref = np.einsum("nij,nlj->nli", rotation_rpy(theta), feet_B)  # into R
        s_ref = rng.integers(0, 2, (N, 4)).astype(float)
        s_ref[0] = 1.0
        s_ref[1] = 0.0
        out = wb.compute(theta, p_ref, s_ref)
        wheel = ROBOT.pin_model.inertias[ROBOT.pin_model.getJointId("FR_wheel")].mass
        self.assertAlmostEqual(wheel, 0.32)
        self.assertAlmostEqual(ROBOT.total_mass, 12.5, places=6)
        np.testing.assert_allclose(out.mass, 12.5 - 0.32 * s_ref.sum(axis=1), atol=1e-9)
        masses = ContactMass(ROBOT)  # the fallback's mass, the same m by the URDF's total less the wheels
        np.testing.assert_allclose(out.mass, [masses(s) for s in s_ref], rtol=1e-14)
        self.assertTrue(out.reachable.all())
        for k in range(N):
            m, com, inertia = self.hand_sum(out.q[k], s_ref[k])
            self.assertAlmostEqual(out.mass[k], m, places=9)
            np.testing.assert_allclose(out.com[k], com, atol=1e-9)
            np.testing.assert_allclose(out.inertia[k], inertia, atol=1e-9)
            # the IK put each touch-down point where the plan wanted it (Eq. 4.4)
            target = feet_B[k] - ROBOT.leg_geometry.hip_offsets
            np.testing.assert_allclose(kin.touchdown_point(ROBOT.leg_geometry, out.q[k]), target, atol=1e-9)
        # a swinging wheel pulls the CoM down and out: all-swing vs all-contact at the same pose
        low = wb.compute(np.zeros((N, 3)), np.repeat(feet_B[:1], N, 0), np.zeros((N, 4)))
        self.assertLess(low.com[0, 2], -0.01)


def sparse_reference(Ad, Bd, x0, x_ref13, q_w, r_w, mask, mu, f_max, constrained=True):
    """The uncondensed QP (Eq. 3.5/3.6): states and all 12 forces per step as variables, dynamics as
    equalities, swing forces constrained to zero; solved by Clarabel (interior point), the cost
    scaled up (same minimiser) since its weights are ~1e-5 and Clarabel's tolerances absolute."""
    scale = 1e4
    prog = MathematicalProgram()
    X = prog.NewContinuousVariables(N, 13, "x")
    U = prog.NewContinuousVariables(N, 12, "u")
    for k in range(N):
        if k == 0:  # x_1 - B_0 u_0 = A_0 x_0
            prog.AddLinearEqualityConstraint(np.hstack([np.eye(13), -Bd[0]]), Ad[0] @ x0,
                                             np.concatenate([X[0], U[0]]))
        else:  # x_{k+1} - A_k x_k - B_k u_k = 0
            prog.AddLinearEqualityConstraint(np.hstack([np.eye(13), -Ad[k], -Bd[k]]), np.zeros(13),
                                             np.concatenate([X[k], X[k - 1], U[k]]))
        prog.AddQuadraticErrorCost(scale * np.diag(q_w), x_ref13[k], X[k])
        prog.AddQuadraticCost(2 * scale * r_w * np.eye(12), np.zeros(12), U[k])
        for leg in range(4):
            f = U[k, 3 * leg:3 * leg + 3]
            if not mask[k, leg]:
                prog.AddBoundingBoxConstraint(0.0, 0.0, f)
            elif constrained:
                prog.AddLinearConstraint(f[2] <= f_max)
                for i in (0, 1):
                    prog.AddLinearConstraint(f[i] <= mu * f[2])
                    prog.AddLinearConstraint(-f[i] <= mu * f[2])
    options = SolverOptions()
    for key in ("tol_gap_abs", "tol_gap_rel", "tol_feas"):
        options.SetOption(ClarabelSolver.id(), key, 1e-10)
    result = ClarabelSolver().Solve(prog, None, options)
    assert result.is_success()
    return result.GetSolution(U), result.GetSolution(X)


class QpTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.solver = MpcSolver(ROBOT, TRIGHT)

    def check_solution(self, sol: MpcSolution, x0, s_ref, cfg: MpcConfig, Ad, Bd):
        self.assertTrue(sol.ok)
        f = sol.forces
        self.assertTrue(np.all(f[s_ref < 0.5] == 0.0), "swing legs carry exactly zero force")
        tol = 1e-4
        self.assertTrue(np.all(f[..., 2] >= -tol) and np.all(f[..., 2] <= cfg.f_max + tol))
        self.assertTrue(np.all(np.abs(f[..., :2]) <= cfg.mu * f[..., 2:3] + tol), "friction pyramid (Eq. 5.49)")
        x = x0
        for k in range(N):  # the predicted trajectory follows Eq. 5.52
            x = Ad[k] @ x + Bd[k] @ f[k].ravel()
            np.testing.assert_allclose(sol.x_pred[k], x, atol=1e-9)

    def test_condensed_equals_uncondensed_under_a_trot(self):
        cfg = TRIGHT
        for speed, yaw_rate, shift in ((0.8, 0.0, 0), (0.5, 1.0, 3), (0.0, 0.0, 7)):
            x0, x_ref, p_ref = plan(speed, yaw_rate)
            x0[3:6] += [0.03, -0.02, -0.02]  # start off the reference, so the QP has work to do
            x0[0] = 0.05
            s_ref = trot_schedule(N, shift)
            sol = self.solver.solve(x0, x_ref, p_ref, s_ref, DT)
            _, Ad, Bd = self.solver.dynamics(x0, x_ref, p_ref, s_ref, DT)
            self.check_solution(sol, x0, s_ref, cfg, Ad, Bd)
            x_ref13 = np.hstack([x_ref, np.full((N, 1), mk.GRAVITY_STATE)])
            U, X = sparse_reference(Ad, Bd, x0, x_ref13, self.solver.q_weights, cfg.force_weight, s_ref > 0.5,
                                    cfg.mu, cfg.f_max)
            np.testing.assert_allclose(sol.forces.reshape(N, 12), U, atol=2e-3)
            np.testing.assert_allclose(sol.x_pred, X, atol=1e-6)

    def test_unconstrained_optimum_is_minus_h_inverse_g(self):
        """Eq. 3.10 against the sparse QP without inequality constraints."""
        x0, x_ref, p_ref = plan(0.5)
        x0[5] -= 0.03
        s_ref = trot_schedule(N, 2)
        _, Ad, Bd = self.solver.dynamics(x0, x_ref, p_ref, s_ref, DT)
        prog = self.solver.program(s_ref)
        Su = np.zeros((N, mk.NX, prog.n_u))
        free = mk.condense(Ad, Bd, x0, prog.cols, prog.offsets, Su)
        x_ref13 = np.hstack([x_ref, np.full((N, 1), mk.GRAVITY_STATE)])
        H, g, _ = mk.qp_cost(Su, free, x_ref13, self.solver.q_weights, TRIGHT.force_weight, prog.offsets)
        U_star = -np.linalg.solve(H, g)  # H and g share the kernel's scale: the same minimiser
        U, _ = sparse_reference(Ad, Bd, x0, x_ref13, self.solver.q_weights, TRIGHT.force_weight, s_ref > 0.5,
                                TRIGHT.mu, TRIGHT.f_max, constrained=False)
        np.testing.assert_allclose(U_star, U.ravel()[prog.kept], atol=1e-4)
        np.testing.assert_allclose(H, H.T, atol=1e-15)

    def test_standing_carries_the_weight_equally(self):
        """All legs in contact, reference = current state, feet placed symmetrically about the CoM."""
        x0, x_ref, p_ref = plan()
        s_ref = np.ones((N, 4))
        for _ in range(3):  # the CoM moves with the legs: a few fixed-point steps centre the feet on it
            model = self.solver.whole_body.compute(np.zeros((N, 3)), p_ref, s_ref)
            p_ref[:, :, :2] += model.com[:, None, :2] - (p_ref[:, :, :2].mean(axis=1, keepdims=True))
        sol = self.solver.solve(x0, x_ref, p_ref, s_ref, DT)
        mg = sol.model.mass[0] * mk.GRAVITY
        self.assertAlmostEqual(sol.model.mass[0], 12.5 - 4 * 0.32)
        f0 = sol.forces[0]
        # the finite horizon (no terminal cost, Eq. 3.3 with P = Q) makes the last steps' forces
        # cheaper to drop, so the first step carries a little more than m g (2-3 %)
        self.assertLess(abs(f0[:, 2].sum() / mg - 1.0), 0.04)
        np.testing.assert_allclose(f0[:, 2], f0[:, 2].mean(), rtol=0.01)
        np.testing.assert_allclose(f0[:, :2], 0.0, atol=0.02 * mg)


class FallbackTest(unittest.TestCase):
    def test_sequence(self):
        good = MpcSolution(np.full((N, 4, 3), 2.0), np.zeros((N, 13)), None, None, {})
        bad = MpcSolution(np.zeros((N, 4, 3)), np.zeros((N, 13)), "solve_failed", None, {})
        memory = np.zeros(14)
        out, memory, code = select_output(bad, memory, np.array([1, 0, 0, 1.0]), 10.0)  # nothing good yet
        self.assertEqual(code, 1 + FAULT_CAUSES.index("solve_failed"))
        np.testing.assert_allclose(out, [0, 0, 49.05, 0, 0, 0, 0, 0, 0, 0, 0, 49.05, 0])
        out, memory, code = select_output(good, memory, np.ones(4), 10.0)
        self.assertEqual((code, out[-1]), (0, 1.0))
        np.testing.assert_allclose(out[:12], 2.0)
        out, memory, code = select_output(bad, memory, np.ones(4), 10.0)  # held for one period
        self.assertEqual(out[-1], 0.0)
        np.testing.assert_allclose(out[:12], 2.0)
        out, memory, code = select_output(bad, memory, np.ones(4), 10.0)  # then stance forces
        np.testing.assert_allclose(out[2::3][:4], 24.525)
        out, memory, code = select_output(bad, memory, np.full(4, np.nan), 10.0)
        self.assertTrue(np.isfinite(out).all())

    def test_real_failures(self):
        x0, x_ref, p_ref = plan(1.0)
        s_ref = trot_schedule(N)
        sol = MpcSolver(ROBOT, MpcConfig(osqp_max_iter=10)).solve(x0, x_ref, p_ref, s_ref, DT)
        self.assertEqual(sol.cause, "solve_failed")
        x_bad = x_ref.copy()
        x_bad[3, 4] = np.nan
        sol = MpcSolver(ROBOT, MpcConfig()).solve(x0, x_bad, p_ref, s_ref, DT)
        self.assertEqual(sol.cause, "bad_input")


class BodyPlanLayoutTest(unittest.TestCase):
    def test_behavior_of_reads_the_packed_behavior_not_t_plan(self):
        x0, x_ref, _ = plan(0.5)
        z3 = np.zeros(3)
        packed = BodyPlan(x_ref, trot_schedule(N), DT, np.zeros(18), z3, z3, z3, z3, np.ones(4), np.zeros(4),
                          np.full(4, 0.2), np.full(4, 0.2), behavior=2.0, t_plan=0.75).pack()
        self.assertEqual(BodyPlan.behavior_of(packed), 2.0)
        self.assertEqual(BodyPlan.behavior_of(packed), BodyPlan.unpack(packed, N).behavior)


class MpcSystemTest(unittest.TestCase):
    def run_system(self, estimate: np.ndarray, dt: float = DT, duration: float = 0.1):
        cfg = MpcConfig()
        x0, x_ref, p_ref = plan(0.5)
        zeros3 = np.zeros(3)
        body = BodyPlan(x_ref, trot_schedule(N), dt, np.zeros(18), zeros3, zeros3, zeros3, zeros3, np.ones(4),
                        np.zeros(4), np.full(4, 0.2), np.full(4, 0.2)).pack()
        feet = FeetPlan(p_ref, np.zeros((4, 3)), np.zeros((4, 3)), np.zeros((4, 3)), np.zeros(4)).pack()
        builder = DiagramBuilder()
        mpc = builder.AddSystem(Mpc(ROBOT, cfg, rate_hz=80.0, offset_s=1e-4))
        for name, value in (("body_plan", body), ("feet_plan", feet), ("estimated_state", estimate)):
            builder.Connect(builder.AddSystem(ConstantVectorSource(value)).get_output_port(),
                            mpc.GetInputPort(name))
        diagram = builder.Build()
        sim = Simulator(diagram)
        sim.AdvanceTo(duration)
        ctx = mpc.GetMyContextFromRoot(sim.get_context())
        return (mpc.GetOutputPort("mpc_forces").Eval(ctx), mpc.GetOutputPort("fault").Eval(ctx)[0],
                mpc.timing_ms(ctx))

    def estimate(self) -> np.ndarray:
        est = es.initial_estimate()
        view = es.EstimatedState(est)
        view.z, view.vx = HEIGHT, 0.5
        return est

    def test_ports_and_solution(self):
        forces, fault, timing = self.run_system(self.estimate())
        self.assertEqual(fault, 0.0)
        self.assertEqual(forces[-1], 1.0)
        f = forces[:12].reshape(4, 3)
        self.assertTrue(np.all(f[[1, 2]] == 0.0))  # FL, HR swing at the first step of this trot
        self.assertGreater(f[:, 2].sum(), 100.0)
        self.assertIsNotNone(timing[0])

    def test_non_finite_estimate_faults_with_finite_output(self):
        est = self.estimate()
        est[0] = np.nan
        forces, fault, _ = self.run_system(est)
        self.assertEqual(fault, 1 + FAULT_CAUSES.index("bad_input"))
        self.assertTrue(np.isfinite(forces).all())
        self.assertEqual(forces[-1], 0.0)
        self.assertAlmostEqual(forces[2] + forces[11], (12.5 - 2 * 0.32) * mk.GRAVITY)

    def test_no_plan_yet_is_not_a_fault(self):
        forces, fault, _ = self.run_system(self.estimate(), dt=0.0)
        self.assertEqual((fault, forces[-1]), (0.0, 0.0))
        self.assertTrue(np.isfinite(forces).all())


class ConfigTest(unittest.TestCase):
    def test_ranges(self):
        self.assertEqual(MpcConfig().check(), [])
        keys = {k for k, _ in MpcConfig(mu=float("nan"), f_max=-1.0, state_weights=[1.0] * 11).check()}
        self.assertEqual(keys, {"mu", "f_max", "state_weights"})


if __name__ == "__main__":
    unittest.main()
