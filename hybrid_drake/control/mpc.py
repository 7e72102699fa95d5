"""Time-varying convex MPC of thesis 5.4: the condensed QP of 3.1.3 over the contact forces.

One tick (`MpcSolver.solve`): the whole-body model of 5.4.1 at every step of the horizon
(model/whole_body.py), the rigid-body dynamics of Eq. 5.47/5.48 linearised about the planned
orientations and discretised exactly (control/mpc_dynamics.py), condensing (Eq. 3.7) into the QP of
Eq. 3.8/3.9 with only the stance legs' forces as variables, the friction pyramid and force bounds
of Eq. 5.49, and a solve by OSQP through Drake's solver interface. The per-tick arithmetic (whole-body
model, dynamics, condensing, cost, prediction) runs in the compiled kernels of control/mpc_kernels.py;
`condense`, `qp_cost` and `MpcSolver.dynamics_reference` below are the same in numpy and pinocchio,
the readable form and the tests' cross-check.

Indexing: step k = 0..N-1 of the horizon takes u_k from x_k to x_{k+1}; x_0 is the estimate and
X_ref rows are x_1..x_N (plan_ports.BodyPlan). Step k uses S_ref[k] and P_ref[k] and is linearised
about the orientation at its start: the estimate's for k = 0 (so the first, applied step is exact,
5.4.3), X_ref[k - 1]'s after that.

Swing-leg forces are not variables at all (eliminated rather than constrained to zero, 5.4.3): the
QP's size, and hence the program, depends on the S_ref pattern. Programs are built once per
pattern and kept in a bounded cache; each tick only overwrites the cost (H, g) in place. The
friction and force-bound constraint depends only on the pattern, mu and f_max, so it is built with
the program and never changes.

Why the cache is not state: a cached program holds structure only (variables, the constant
constraint, a cost whose every coefficient is overwritten before each solve), and Drake's OSQP
interface creates OSQP's workspace anew in every Solve (no warm start). A solve's result is thus a
function of the tick's inputs alone, whatever the cache held before: the cache is a memo of a pure
function, like a compiled expression, and a re-initialised Simulator or a second Context gets the
same results. (Not thread-safe: one solver object must not solve from two threads at once.)
Prebuilding is not an option: a pattern is the whole N x 4 S_ref, 2^(4N) of them, of which a
periodic gait visits at most N.
"""

from __future__ import annotations

import time
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
from pydrake.solvers import MathematicalProgram, OsqpSolver, SolverOptions

from hybrid_drake.config.locomotion_config import MpcConfig
from hybrid_drake.control import mpc_dynamics as dyn
from hybrid_drake.control import mpc_kernels as mk
from hybrid_drake.model.robot_model import RobotModel
from hybrid_drake.model.whole_body import BodyModel, WholeBodyModel

FAULT_CAUSES = ("solve_failed", "non_finite_solution", "bad_input")
ROWS_PER_FOOT = 5  # Eq. 5.49: four pyramid faces and the normal-force bounds


def friction_constraints(n_feet: int, mu: float, f_max: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(C, lower, upper) with lower <= C U <= upper for n_feet stacked 3D forces (Eq. 5.49):
    mu f_z -+ f_x >= 0, mu f_z -+ f_y >= 0 (square pyramid) and 0 <= f_z <= f_max."""
    block = np.array([[-1.0, 0.0, mu], [1.0, 0.0, mu], [0.0, -1.0, mu], [0.0, 1.0, mu], [0.0, 0.0, 1.0]])
    C = np.kron(np.eye(n_feet), block)
    lower = np.zeros(ROWS_PER_FOOT * n_feet)
    upper = np.tile([np.inf, np.inf, np.inf, np.inf, f_max], n_feet)
    return C, lower, upper


def condense(Ad: np.ndarray, Bd: np.ndarray, x0: np.ndarray, columns: list[np.ndarray],
             Su: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """X = Su U + free (Eq. 3.7) for x_{k+1} = Ad_k x_k + Bd_k u_k (Eq. 5.52).

    Ad (N, 13, 13), Bd (N, 13, 12), columns[k] the kept input columns of step k (the stance legs'
    force components), U those kept inputs stacked over the steps. Returns Su (N, 13, n_u), block
    lower triangular (Su[k] block j = Ad_k..Ad_{j+1} Bd_j), and free (N, 13) = Ad_k..Ad_0 x0.
    Su may be passed in preallocated (zeros above the block diagonal are never written).
    """
    n = Ad.shape[0]
    offsets = np.cumsum([0] + [len(c) for c in columns])
    Su = np.zeros((n, Ad.shape[1], offsets[-1])) if Su is None else Su
    free = np.empty((n, Ad.shape[1]))
    x = x0
    for k in range(n):
        lo, hi = offsets[k], offsets[k + 1]
        if k:
            np.matmul(Ad[k], Su[k - 1, :, :lo], out=Su[k, :, :lo])
        Su[k, :, lo:hi] = Bd[k][:, columns[k]]
        x = free[k] = Ad[k] @ x
    return Su, free


def qp_cost(Su: np.ndarray, free: np.ndarray, x_ref: np.ndarray, q_weights: np.ndarray,
            r_weight: float) -> tuple[np.ndarray, np.ndarray]:
    """H = 2 (Su^T Q Su + R), g = 2 Su^T Q (free - X_ref) of Eq. 3.9 (tracking form), with Q =
    diag(q_weights) on every step (13 weights, the 13th on gravity normally 0) and R = r_weight I.
    Rows of zero weight are skipped (they add nothing)."""
    rows = np.flatnonzero(q_weights)
    sq = np.sqrt(q_weights[rows])
    W = (Su[:, rows, :] * sq[:, None]).reshape(-1, Su.shape[2])
    e = ((free - x_ref)[:, rows] * sq).ravel()
    H = W.T @ W
    H[np.diag_indices_from(H)] += r_weight
    return 2.0 * H, 2.0 * (W.T @ e)


def stance_forces(contact: np.ndarray, mass: float) -> np.ndarray:
    """Weight-carrying forces (4, 3) in G: m g shared equally by the legs in contact, zero if none."""
    on = np.asarray(contact) > 0.5
    out = np.zeros((4, 3))
    if on.any():
        out[on, 2] = mass * dyn.GRAVITY / on.sum()
    return out


def initial_state(estimate_rpy: np.ndarray, position: np.ndarray, omega_G: np.ndarray, velocity: np.ndarray,
                  yaw_ref: float) -> np.ndarray:
    """x_0 (13) from the estimate, with the yaw unwrapped to within pi of the plan's first yaw (the
    planner integrates yaw without wrapping, the estimator wraps it to (-pi, pi])."""
    x0 = np.concatenate([estimate_rpy, position, omega_G, velocity, [dyn.GRAVITY_STATE]])
    x0[2] += 2.0 * np.pi * np.round((yaw_ref - x0[2]) / (2.0 * np.pi))
    return x0


def _kernel_array(a: np.ndarray) -> np.ndarray:
    """float64, C-contiguous and writeable (numba compiles a read-only array as a new signature), copied
    only if it is not already."""
    return np.require(a, dtype=float, requirements=("C", "W"))


@dataclass
class MpcSolution:
    """One tick's result. forces (N, 4, 3) in G, zero on swing legs; x_pred (N, 13) the predicted
    x_1..x_N; cause None or one of FAULT_CAUSES; times_ms the split of the tick (for the bench)."""

    forces: np.ndarray
    x_pred: np.ndarray
    cause: str | None
    model: BodyModel | None
    times_ms: dict[str, float]

    @property
    def ok(self) -> bool:
        return self.cause is None


class _PatternProgram:
    """The condensed QP for one S_ref pattern: its MathematicalProgram, variable map and buffers."""

    def __init__(self, mask: np.ndarray, mu: float, f_max: float):
        n = mask.shape[0]
        self.columns = [np.flatnonzero(np.repeat(mask[k], 3)) for k in range(n)]
        self.kept = np.flatnonzero(np.repeat(mask.ravel(), 3))  # indices into the (N*12) force vector
        self.n_u = len(self.kept)
        # The same column map for the kernels (mpc_kernels.condense): column within the step, step starts.
        self.cols = np.ascontiguousarray(self.kept % dyn.NU, dtype=np.int64)
        self.offsets = np.cumsum([0] + [len(c) for c in self.columns]).astype(np.int64)
        self.Su = np.zeros((n, dyn.NX, self.n_u))
        self.prog = MathematicalProgram()
        self.u = self.prog.NewContinuousVariables(self.n_u, "f")
        if self.n_u:
            self.cost = self.prog.AddQuadraticCost(np.eye(self.n_u), np.zeros(self.n_u), self.u, is_convex=True)
            C, lower, upper = friction_constraints(self.n_u // 3, mu, f_max)
            self.prog.AddLinearConstraint(C, lower, upper, self.u)


class MpcSolver:
    """The MPC of 5.4 as a numpy-in, numpy-out object (no Context). See the module docstring."""

    def __init__(self, robot: RobotModel, config: MpcConfig):
        self.config = config
        self.horizon = config.horizon_steps
        self.whole_body = WholeBodyModel(robot, self.horizon)  # the pinocchio reference; masses
        self._kernel = mk.WholeBodyKernel(robot)  # what `dynamics` runs: the same model, compiled
        self.q_weights = np.array(list(config.state_weights) + [0.0])
        self._solver = OsqpSolver()
        self._options = SolverOptions()
        for key, value in (("eps_abs", config.osqp_eps_abs), ("eps_rel", config.osqp_eps_rel),
                           ("max_iter", int(config.osqp_max_iter)), ("polishing", int(config.osqp_polish)),
                           ("scaling", int(config.osqp_scaling)),
                           ("verbose", 0)):
            self._options.SetOption(self._solver.id(), key, value)
        self._programs: OrderedDict[bytes, _PatternProgram] = OrderedDict()

    def program(self, s_ref: np.ndarray) -> _PatternProgram:
        """The program for this contact pattern, built on first use (least recently used dropped)."""
        mask = np.asarray(s_ref) > 0.5
        key = np.packbits(mask).tobytes() + bytes([mask.shape[0]])  # the rows too: a jump's horizon shrinks
        prog = self._programs.get(key)
        if prog is None:
            prog = _PatternProgram(mask, self.config.mu, self.config.f_max)
            self._programs[key] = prog
            if len(self._programs) > self.config.program_cache_size:
                self._programs.popitem(last=False)
        else:
            self._programs.move_to_end(key)
        return prog

    def dynamics(self, x0: np.ndarray, x_ref: np.ndarray, p_ref: np.ndarray, s_ref: np.ndarray,
                 dt: float) -> tuple[BodyModel, np.ndarray, np.ndarray]:
        """Whole-body model (5.4.1) and the discrete (Ad, Bd) of every step (Eq. 5.43-5.52), by the
        kernels of mpc_kernels.py (`dynamics_reference` is the same by numpy and pinocchio)."""
        theta = np.vstack([x0[None, dyn.THETA], x_ref[:-1, dyn.THETA]])
        p_ref = _kernel_array(p_ref)
        R, q, ok, mass, com, inertia = mk.whole_body(theta, p_ref, _kernel_array(s_ref),
                                                     *self._kernel.constants())
        Ad, Bd = mk.discrete_dynamics(theta, R, inertia, com, mass, p_ref, float(dt))
        return BodyModel(mass, com, inertia, q, ok > 0.5, R), Ad, Bd

    def dynamics_reference(self, x0: np.ndarray, x_ref: np.ndarray, p_ref: np.ndarray, s_ref: np.ndarray,
                           dt: float) -> tuple[BodyModel, np.ndarray, np.ndarray]:
        """`dynamics` by model/whole_body.py (pinocchio) and mpc_dynamics.py (numpy): the cross-check."""
        theta = np.vstack([x0[None, dyn.THETA], x_ref[:-1, dyn.THETA]])
        model = self.whole_body.compute(theta, p_ref, s_ref)
        r = dyn.moment_arms(model.R, p_ref, model.com)
        A, B = dyn.continuous_dynamics(theta, r, dyn.world_inertia(model.R, model.inertia), model.mass)
        Ad, Bd = dyn.discretize(A, B, dt)
        return model, Ad, Bd

    def solve(self, x0: np.ndarray, x_ref: np.ndarray, p_ref: np.ndarray, s_ref: np.ndarray,
              dt: float) -> MpcSolution:
        """One MPC tick. x0 (13) from `initial_state`, x_ref (N, 12) X_ref (Eq. 5.7), p_ref (N, 4, 3)
        P_ref in R (Eq. 5.28), s_ref (N, 4) S_ref, dt the step, s."""
        n = self.horizon
        t0 = time.perf_counter()
        zeros = np.zeros((n, 4, 3))
        if not (dt > 0.0 and np.isfinite(dt) and np.isfinite(x0).all() and np.isfinite(x_ref).all()
                and np.isfinite(p_ref).all() and np.isfinite(s_ref).all()):
            return MpcSolution(zeros, np.zeros((n, dyn.NX)), "bad_input", None, {})
        x0 = _kernel_array(x0)
        x_ref13 = np.hstack([x_ref, np.full((n, 1), dyn.GRAVITY_STATE)])
        # Rows marked -1 lie past a jump's shrinking horizon (5.1.2, planning/jump_planner.py): the QP
        # is solved over the m rows before them only; the dropped rows' forces are zero.
        m = n if s_ref[-1, 0] > -0.5 else int(np.argmax(s_ref[:, 0] < -0.5))
        m = max(m, 1)
        s_in = np.maximum(s_ref, 0.0)
        model, Ad, Bd = self.dynamics(x0, x_ref, p_ref, s_in, dt)
        t1 = time.perf_counter()
        if m < n:
            Ad, Bd, x_ref13, s_in = Ad[:m], Bd[:m], x_ref13[:m], s_in[:m]
        prog = self.program(s_in)
        free = mk.condense(Ad, Bd, x0, prog.cols, prog.offsets, prog.Su)
        Su = prog.Su
        if m < n:
            return self._solve_short(prog, Su, free, x_ref13, model, n, t0, t1)
        times = {"model_ms": (t1 - t0) * 1e3}
        if prog.n_u == 0:  # in flight for the whole horizon: nothing to choose
            times.update(condense_ms=(time.perf_counter() - t1) * 1e3, solve_ms=0.0)
            return MpcSolution(zeros, free, None, model, times)
        # The cost of Eq. 3.9 scaled by 1 / max(diag H): the same minimiser, and OSQP's tolerances stay
        # meaningful (mpc_kernels.qp_cost; `qp_cost` above is the same in numpy).
        H, g, _ = mk.qp_cost(Su, free, x_ref13, self.q_weights, float(self.config.force_weight), prog.offsets)
        t2 = time.perf_counter()
        prog.cost.evaluator().UpdateCoefficients(H, g, 0.0, True)
        result = self._solver.Solve(prog.prog, None, self._options)
        t3 = time.perf_counter()
        times.update(condense_ms=(t2 - t1) * 1e3, solve_ms=(t3 - t2) * 1e3)
        if not result.is_success():
            return MpcSolution(zeros, free, "solve_failed", model, times)
        U = result.GetSolution(prog.u)
        if not np.isfinite(U).all():
            return MpcSolution(zeros, free, "non_finite_solution", model, times)
        forces = np.zeros(n * 12)
        forces[prog.kept] = U
        return MpcSolution(forces.reshape(n, 4, 3), mk.predict(Su, free, U), None, model, times)

    def _solve_short(self, prog: _PatternProgram, Su: np.ndarray, free: np.ndarray, x_ref13: np.ndarray,
                     model: BodyModel, n: int, t0: float, t1: float) -> MpcSolution:
        """The QP over a shrunk horizon of m < N rows; forces and x_pred padded back to N rows (the
        last predicted state repeated), as the callers expect."""
        m = free.shape[0]
        forces = np.zeros(n * 12)
        x_pred = np.vstack([free, np.repeat(free[-1:], n - m, axis=0)])
        times = {"model_ms": (t1 - t0) * 1e3}
        if prog.n_u == 0:
            times.update(condense_ms=(time.perf_counter() - t1) * 1e3, solve_ms=0.0)
            return MpcSolution(forces.reshape(n, 4, 3), x_pred, None, model, times)
        H, g, _ = mk.qp_cost(Su, free, x_ref13, self.q_weights, float(self.config.force_weight), prog.offsets)
        t2 = time.perf_counter()
        prog.cost.evaluator().UpdateCoefficients(H, g, 0.0, True)
        result = self._solver.Solve(prog.prog, None, self._options)
        times.update(condense_ms=(t2 - t1) * 1e3, solve_ms=(time.perf_counter() - t2) * 1e3)
        if not result.is_success():
            return MpcSolution(forces.reshape(n, 4, 3), x_pred, "solve_failed", model, times)
        U = result.GetSolution(prog.u)
        if not np.isfinite(U).all():
            return MpcSolution(forces.reshape(n, 4, 3), x_pred, "non_finite_solution", model, times)
        forces[prog.kept] = U
        pred = mk.predict(Su, free, U)
        x_pred = np.vstack([pred, np.repeat(pred[-1:], n - m, axis=0)])
        return MpcSolution(forces.reshape(n, 4, 3), x_pred, None, model, times)


def select_output(solution: MpcSolution, memory: np.ndarray, contact_now: np.ndarray,
                  mass_now: float) -> tuple[np.ndarray, np.ndarray, int]:
    """The block's output after a tick, with the fallback of issue #9.

    memory (14): last good first-step forces (12), 1 if there are any, failed ticks in a row.
    A good solution is passed on (status 1). After a failure: the last good forces for one more
    MPC period (the first failed tick), then weight-carrying stance forces (`stance_forces` over
    contact_now with mass_now); status 0 either way. Returns (mpc_forces (13), new memory, fault
    code: 0 ok, else 1 + index into FAULT_CAUSES). Nothing non-finite is ever returned.
    """
    memory = memory.copy()
    if solution.ok:
        first = solution.forces[0].ravel()
        memory[:12], memory[12], memory[13] = first, 1.0, 0.0
        return np.append(first, 1.0), memory, 0
    memory[13] += 1.0
    if memory[12] > 0.5 and memory[13] <= 1.0 and np.isfinite(memory[:12]).all():
        held = memory[:12]
    else:
        contact = contact_now if np.isfinite(contact_now).all() else np.ones(4)
        held = stance_forces(contact, mass_now).ravel()
    return np.append(held, 0.0), memory, 1 + FAULT_CAUSES.index(solution.cause)
