"""The controller diagram's contract: the arbiter's choices and fault latching, sample-to-command
latency with staggered events, metrics `faults`, and the one-way import direction of the layout."""

from __future__ import annotations

import ast
import dataclasses
import json
import subprocess
import sys
import tempfile
import unittest
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from hybrid_drake.app.metrics import check_expect
from hybrid_drake.config.controller_config import load_controller_config
from hybrid_drake.config.scenario import Expect
from hybrid_drake.control.arbiter import GAIN_MAX, MODES, CommandArbiter, check_command, choose_mode, damping_command
from hybrid_drake.diagrams.controller import build_controller
from hybrid_drake.diagrams.locomotion import STAGES
from hybrid_drake.model.commands import MODIFIED_COMMAND_SIZE, default_command
from hybrid_drake.model.robot_interface import N_JOINTS, ROBOT_OUTPUTS
from hybrid_drake.model.robot_model import RobotModel

ROBOT = RobotModel.load("wheeled_mini_cheetah")
ROOT = Path(__file__).resolve().parents[1]


class SampledImu(LeafSystem):
    """An IMU sampled like the simulated one (periodic update at offset 0) whose orientation reads
    NaN from the sample at `t_fault` on; angular velocity changes every sample (never stale)."""

    def __init__(self, period: float, t_fault: float):
        super().__init__()
        self._t_fault = t_fault
        self._s = self.DeclareDiscreteState(np.array([1.0, 0, 0, 0, 0, 0, 0, 0, 0, 9.81]))
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareVectorOutputPort("imu_orientation", 4, lambda c, o: o.SetFromVector(
            c.get_discrete_state(self._s).get_value()[:4]), prerequisites_of_calc={self.all_state_ticket()})
        self.DeclareVectorOutputPort("imu_angular_velocity", 3, lambda c, o: o.SetFromVector(
            c.get_discrete_state(self._s).get_value()[4:7]), prerequisites_of_calc={self.all_state_ticket()})
        self.DeclareVectorOutputPort("imu_linear_acceleration", 3, lambda c, o: o.SetFromVector(
            c.get_discrete_state(self._s).get_value()[7:10]), prerequisites_of_calc={self.all_state_ticket()})

    def _update(self, context, state) -> None:
        t = context.get_time()
        s = context.get_discrete_state(self._s).get_value().copy()
        s[4] += 1e-5  # a different sample every tick
        if t >= self._t_fault - 1e-9:
            s[:4] = np.nan
        state.set_value(self._s, s)


def controller_with_imu(t_fault: float, stagger: float):
    cfg = load_controller_config("wheeled_mini_cheetah", {
        "rates": {"event_stagger_s": stagger}, "estimator": {"max_consecutive_rejections": 1}})
    parts = build_controller(ROBOT, cfg)
    builder = DiagramBuilder()
    ctrl = builder.AddSystem(parts.diagram)
    imu = builder.AddSystem(SampledImu(1.0 / cfg.rates.estimator_hz, t_fault))
    rest = np.tile(ROBOT.params.rest_pose, 4)
    for name, size in ROBOT_OUTPUTS.items():
        if name.startswith("imu"):
            builder.Connect(imu.GetOutputPort(name), ctrl.GetInputPort(name))
        else:
            value = rest if name == "leg_joint_position" else np.zeros(size)
            builder.Connect(builder.AddSystem(ConstantVectorSource(value)).get_output_port(), ctrl.GetInputPort(name))
    builder.Connect(builder.AddSystem(ConstantVectorSource(default_command())).get_output_port(),
                    ctrl.GetInputPort("user_command"))
    builder.ExportOutput(ctrl.GetOutputPort("faults"), "faults")
    return builder.Build(), parts


class LatencyTest(unittest.TestCase):
    def latch_delay(self, stagger: float) -> float:
        t_fault = 0.1
        diagram, parts = controller_with_imu(t_fault, stagger)
        sim = Simulator(diagram)
        sim.AdvanceTo(0.12)
        faults = parts.arbiter.fault_table.decode(diagram.GetOutputPort("faults").Eval(sim.get_context()))
        self.assertEqual([f["block"] for f in faults], ["state_estimator"])
        return faults[0]["t"] - t_fault

    def test_sample_reaches_the_arbiter_within_one_period(self):
        """A bad IMU sample taken at t is rejected by the estimator and latched by the arbiter (the
        last block before the joint command) before the next sample: staggered events."""
        self.assertLess(self.latch_delay(1e-4), 0.002)
        arbiter_stage = STAGES["arbiter"] * 1e-4
        self.assertAlmostEqual(self.latch_delay(1e-4), arbiter_stage, delta=1e-6)  # the arbiter's stage

    def test_without_stagger_it_takes_a_period_longer(self):
        """The same chain with simultaneous events: the estimator reads the sensors' state before their
        update, i.e. the previous sample, so the bad one is seen a whole period later. (Drake applies
        unrestricted updates, the estimator's, before discrete ones, so the arbiter adds no period.)"""
        self.assertAlmostEqual(self.latch_delay(0.0), 0.002, delta=1e-6)


class LocomotionSource(LeafSystem):
    """Stands in for the locomotion controller of #7: a fixed command that turns NaN at t_bad."""

    def __init__(self, q: np.ndarray, t_bad: float):
        super().__init__()
        self._q, self._t_bad = q, t_bad
        self.DeclareVectorOutputPort("joint_desired_state", 2 * N_JOINTS, self._desired)
        self.DeclareVectorOutputPort("joint_feedforward_torque", N_JOINTS, lambda c, o: o.SetFromVector(
            np.zeros(N_JOINTS)))
        self.DeclareVectorOutputPort("contact_schedule", 8, lambda c, o: o.SetFromVector(
            [1.0, 0.0, 0.0, 1.0, 0.5, 0.5, 0.5, 0.5]))  # a trot's diagonal pair
        self.DeclareVectorOutputPort("joint_gains", 2 * N_JOINTS, lambda c, o: o.SetFromVector(
            np.concatenate([np.full(N_JOINTS, 3.0), np.full(N_JOINTS, 0.5)])))  # WBIC-like low gains

    def _desired(self, context, output: BasicVector) -> None:
        bad = context.get_time() >= self._t_bad
        output.SetFromVector(np.full(2 * N_JOINTS, np.nan) if bad else np.concatenate([self._q, np.zeros(N_JOINTS)]))


class ArbiterTest(unittest.TestCase):
    def setUp(self):
        lo, hi = ROBOT.leg_position_limits
        self.q_lo = np.concatenate([lo, np.full((4, 1), -np.inf)], axis=1).ravel()
        self.q_hi = np.concatenate([hi, np.full((4, 1), np.inf)], axis=1).ravel()
        self.q_ok = np.concatenate([np.tile(ROBOT.params.rest_pose, (4, 1)), np.zeros((4, 1))], axis=1).ravel()

    def test_check_command(self):
        v, tau = ROBOT.velocity_limits, ROBOT.effort_limits
        good = np.concatenate([self.q_ok, np.zeros(N_JOINTS)])
        gains = (np.zeros(2 * N_JOINTS), *GAIN_MAX)
        self.assertEqual(check_command(good, np.zeros(N_JOINTS), self.q_lo, self.q_hi, v, tau, *gains), 0)
        bad = good.copy()
        bad[3] = np.nan
        self.assertEqual(check_command(bad, np.zeros(N_JOINTS), self.q_lo, self.q_hi, v, tau, *gains), 1)
        far = good.copy()
        far[0] = self.q_hi[0] + 0.1
        self.assertEqual(check_command(far, np.zeros(N_JOINTS), self.q_lo, self.q_hi, v, tau, *gains), 2)
        self.assertEqual(check_command(good, tau * 1.01, self.q_lo, self.q_hi, v, tau, *gains), 2)

    def test_policy(self):
        self.assertEqual(MODES[choose_mode(True, True, {}, True)], "locomotion")
        self.assertEqual(MODES[choose_mode(True, False, {}, True)], "hold")  # still standing up
        self.assertEqual(MODES[choose_mode(True, True, {"state_estimator": 1}, True)], "hold")
        self.assertEqual(MODES[choose_mode(False, True, {}, True)], "hold")
        self.assertEqual(MODES[choose_mode(True, True, {"locomotion": 1}, False)], "damping")

    def test_damping_is_finite_and_in_limits(self):
        q_legs = np.tile(ROBOT.params.rest_pose, 4).astype(float)
        q_legs[4] = np.nan
        desired, tau = damping_command(q_legs, np.array([1.0, np.inf, 0.0, 0.0]), self.q_lo, self.q_hi)
        self.assertTrue(np.all(np.isfinite(desired)) and np.all(tau == 0.0))
        self.assertTrue(np.all(desired[N_JOINTS:] == 0.0))
        q = desired[:N_JOINTS]
        self.assertTrue(np.all(q >= self.q_lo) and np.all(q <= self.q_hi))

    def run_arbiter(self, hold_q: np.ndarray, t_bad: float, until: float, handover_s: float = 0.0,
                    loco_q: np.ndarray | None = None):
        arbiter = CommandArbiter(ROBOT, {"state_estimator": ("samples_rejected",)}, 500.0, 3e-4, stand_up_s=0.01,
                                 handover_s=handover_s)
        builder = DiagramBuilder()
        arb = builder.AddSystem(arbiter)
        if loco_q is None:
            loco_q = self.q_ok + 0.01 * (np.arange(N_JOINTS) % 4 == 3)
        loco = builder.AddSystem(LocomotionSource(loco_q, t_bad))
        consts = {"modified_command": np.zeros(MODIFIED_COMMAND_SIZE),
                  "hold_joint_desired_state": np.concatenate([hold_q, np.zeros(N_JOINTS)]),
                  "hold_joint_feedforward_torque": np.zeros(N_JOINTS),
                  "hold_contact_schedule": np.array([1.0] * 4 + [-1.0] * 4),
                  "hold_joint_gains": np.concatenate([np.full(N_JOINTS, 60.0), np.full(N_JOINTS, 1.5)]),
                  "leg_joint_position": np.tile(ROBOT.params.rest_pose, 4), "wheel_position": np.zeros(4),
                  "fault_state_estimator": np.zeros(1)}
        for name, value in consts.items():
            builder.Connect(builder.AddSystem(ConstantVectorSource(value)).get_output_port(), arb.GetInputPort(name))
        for port in ("joint_desired_state", "joint_feedforward_torque", "contact_schedule", "joint_gains"):
            builder.Connect(loco.GetOutputPort(port), arb.GetInputPort(f"locomotion_{port}"))
        log = LogVectorOutput(arb.GetOutputPort("joint_desired_state"), builder, 0.002)
        diagram = builder.Build()
        sim = Simulator(diagram)
        sim.AdvanceTo(until)
        ctx = arbiter.GetMyContextFromRoot(sim.get_context())
        out = {p: arbiter.GetOutputPort(p).Eval(ctx) for p in
               ("joint_desired_state", "controller_mode", "faults", "contact_schedule", "joint_gains")}
        out["log"] = log.FindLog(sim.get_context()).data().T
        return out, arbiter

    def test_handover_to_locomotion_without_a_jump(self):
        """Stand/hold -> locomotion 0.1 rad apart on every leg joint: blended over handover_s, every
        500 Hz step stays small; without the blend the whole 0.1 rad arrives in one step."""
        loco_q = self.q_ok + 0.1 * (np.arange(N_JOINTS) % 4 != 3)
        steps = {}
        for handover in (0.25, 0.0):
            out, _ = self.run_arbiter(self.q_ok, t_bad=10.0, until=0.4, handover_s=handover, loco_q=loco_q)
            steps[handover] = np.abs(np.diff(out["log"][:, :N_JOINTS], axis=0)).max()
            np.testing.assert_allclose(out["joint_desired_state"][:N_JOINTS], loco_q)
        self.assertLess(steps[0.25], 0.1 * 1.5 * 0.002 / 0.25 * 1.01)  # the smoothstep's steepest slope
        self.assertGreater(steps[0.0], 0.099)

    def test_locomotion_used_then_nan_falls_back_to_hold(self):
        out, _ = self.run_arbiter(self.q_ok, t_bad=1.0, until=0.05)
        self.assertEqual(MODES[int(out["controller_mode"][0])], "locomotion")
        np.testing.assert_array_equal(out["contact_schedule"][:4], [1, 0, 0, 1])  # the estimator gets its plan
        np.testing.assert_array_equal(out["joint_gains"][:N_JOINTS], 3.0)  # and the drives its gains
        out, arbiter = self.run_arbiter(self.q_ok, t_bad=0.05, until=0.06)
        self.assertEqual(MODES[int(out["controller_mode"][0])], "hold")
        np.testing.assert_array_equal(out["joint_desired_state"][:N_JOINTS], self.q_ok)
        faults = arbiter.fault_table.decode(out["faults"])
        self.assertEqual([(f["block"], f["cause"]) for f in faults], [("locomotion", "non_finite_command")])
        self.assertAlmostEqual(faults[0]["t"], 0.0503, delta=1e-6)  # the first arbiter tick after t_bad

    def test_bad_hold_command_gives_damping(self):
        q = self.q_ok.copy()
        q[1] = np.nan
        out, arbiter = self.run_arbiter(q, t_bad=0.0, until=0.02)
        self.assertEqual(MODES[int(out["controller_mode"][0])], "damping")
        self.assertTrue(np.all(np.isfinite(out["joint_desired_state"])))
        np.testing.assert_array_equal(out["joint_gains"], np.concatenate([np.zeros(N_JOINTS), np.full(N_JOINTS, 1.5)]))
        blocks = {f["block"] for f in arbiter.fault_table.decode(out["faults"])}
        self.assertEqual(blocks, {"stand_hold", "locomotion"})


class FaultsInMetricsTest(unittest.TestCase):
    def test_max_faults_fails_on_a_fault(self):
        metrics = {"faults": [{"t": 1.5, "block": "state_estimator", "cause": "samples_rejected"}]}
        self.assertEqual(check_expect(Expect(max_faults=1), metrics), [])
        self.assertIn("expect.max_faults", check_expect(Expect(max_faults=0), metrics)[0])

    def test_run_reports_an_injected_sensor_fault(self):
        """End to end: NaN orientation samples -> estimator fault -> arbiter -> metrics.json, and an
        `expect.max_faults: 0` then fails the run with exit code 1."""
        with tempfile.TemporaryDirectory() as out:
            proc = subprocess.run([sys.executable, "-m", "hybrid_drake.app.cli", "run", "sensor_dropout", "--quiet",
                                   "--out", out, "--set", "duration=1.7", "--set", "expect.max_faults=0"],
                                  capture_output=True, text=True, timeout=600)
            self.assertEqual(proc.returncode, 1, proc.stderr)
            self.assertIn("expect.max_faults", proc.stderr)
            metrics = json.loads((Path(out) / "metrics.json").read_text())
        faults = metrics["faults"]
        self.assertEqual([(f["block"], f["cause"]) for f in faults], [("state_estimator", "samples_rejected")])
        self.assertGreater(faults[0]["t"], 1.5)
        self.assertLess(faults[0]["t"], 1.5 + 0.002 * 11)  # max_consecutive_rejections = 10 ticks, plus latch


# Layers of DESIGN.md: a module may import its own layer's peers and any lower layer, never a higher one;
# the controller's blocks never import sim or hardware, and control reads the planners' port layouts
# from model/ (contracts), never from planning.
LAYER = {"config": 0, "model": 1, "control": 2, "planning": 2, "estimation": 2, "sim": 2, "hardware": 2,
         "diagrams": 3, "app": 4}
CONTROLLER = {"control", "planning", "estimation"}
FORBIDDEN = {("control", "planning")}
# The hardware package's rooms: the robot side never imports the simulated robot (virtual), and the
# protocols (frame layouts, drivers of one device) import no other room.
HARDWARE_ROOMS = ("protocols", "robot", "virtual", "timing")
ROOM_FORBIDDEN = {("protocols", r) for r in ("robot", "virtual", "timing")} | {
    ("robot", "virtual"), ("timing", "virtual")}
PACKAGE_DIRS = {**{p: ROOT / "hybrid_drake" / p for p in LAYER if p not in ("diagrams", "hardware")},
                "diagrams": ROOT / "diagrams", "hardware": ROOT / "hardware"}


def package_of(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[0] == "hybrid_drake" and parts[1] in LAYER else None


def room_of(module: str) -> str | None:
    parts = module.split(".")
    return parts[2] if len(parts) > 3 and parts[1] == "hardware" and parts[2] in HARDWARE_ROOMS else None


def imports_of(path: Path) -> set[str]:
    """Every module `path` imports, at any depth (an import inside a function counts too):
    `from package import module` names the module."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
            out.update(f"{node.module}.{a.name}" for a in node.names)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
    return out


def sources() -> dict[str, Path]:
    """'<package>/<path in it>' -> file, every module of every layer (the hardware rooms included)."""
    out = {}
    for package, folder in PACKAGE_DIRS.items():
        for f in folder.rglob("*.py"):
            out[f"{package}/{f.relative_to(folder).as_posix()}"] = f
    return out


def module_name(name: str) -> str:
    """'hardware/robot/safety.py' -> 'hybrid_drake.hardware.robot.safety'."""
    return "hybrid_drake." + name.removesuffix(".py").removesuffix("/__init__").replace("/", ".")


def violations(files: dict[str, Path]) -> list[str]:
    bad = []
    for name, path in files.items():
        mine = name.split("/")[0]
        my_room = room_of(module_name(name))
        for module in imports_of(path):
            other = package_of(module)
            if other is None:
                continue
            if (LAYER[other] > LAYER[mine] or (mine in CONTROLLER and other in ("sim", "hardware"))
                    or (mine, other) in FORBIDDEN or (my_room, room_of(module)) in ROOM_FORBIDDEN):
                bad.append(f"{name} imports {module}")
    return bad


def import_cycles(files: dict[str, Path]) -> list[list[str]]:
    """The project's import cycles (strongly connected groups of modules), function-level imports included."""
    graph = {module_name(n): set() for n in files}
    for n, path in files.items():
        graph[module_name(n)] = {m for m in imports_of(path) if m in graph and m != module_name(n)}
    index, low, stack, on_stack, cycles = {}, {}, [], set(), []

    def visit(v: str) -> None:  # Tarjan's algorithm
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                cycles.append(sorted(group))

    for v in graph:
        if v not in index:
            visit(v)
    return cycles


class ImportDirectionTest(unittest.TestCase):
    def test_imports_run_one_way(self):
        files = sources()
        self.assertGreater(len(files), 30)
        self.assertTrue(any(room_of(module_name(n)) == "virtual" for n in files))
        self.assertEqual(violations(files), [])

    def test_the_check_catches_a_reversed_import(self):
        with tempfile.TemporaryDirectory() as tmp:
            bad = {"model/bad.py": "from hybrid_drake.diagrams.simulation import build_simulation\n",
                   "control/worse.py": "import hybrid_drake.sim.plant\n",
                   "control/contract.py": "def f():\n    from hybrid_drake.planning.plan_ports import BodyPlan\n",
                   "hardware/robot/sim.py": "from hybrid_drake.hardware.virtual import virtual_robot\n",
                   "hardware/protocols/up.py": "from hybrid_drake.hardware.robot.safety import Fault\n"}
            files = {}
            for name, text in bad.items():
                files[name] = Path(tmp) / name.replace("/", "_")
                files[name].write_text(text)
            self.assertEqual({v.split(' imports ')[0] for v in violations(files)}, set(bad))

    def test_no_import_cycle(self):
        self.assertEqual(import_cycles(sources()), [])

    def test_the_cycle_check_finds_one_hidden_in_a_function(self):
        with tempfile.TemporaryDirectory() as tmp:
            a, b = Path(tmp) / "a.py", Path(tmp) / "b.py"
            a.write_text("from hybrid_drake.hardware.config import HardwareConfig\n")
            b.write_text("def load():\n    from hybrid_drake.hardware.robot import safety\n")
            self.assertEqual(import_cycles({"hardware/robot/safety.py": a, "hardware/config.py": b}),
                             [["hybrid_drake.hardware.config", "hybrid_drake.hardware.robot.safety"]])

    def test_no_flat_modules_left(self):
        flat = [p.name for p in (ROOT / "hybrid_drake").glob("*.py") if p.name != "__init__.py"]
        self.assertEqual(flat, [])
        self.assertEqual(sorted(p.name for p in (ROOT / "hardware").glob("*.py")),
                         ["__init__.py", "config.py", "loading.py"])


# Names the blocks give the port vectors and packed layouts they index (estimate, commands, plans, states,
# packed configs): an index into one is taken from its layout, never a bare number.
PORT_VECTOR_NAMES = {"est", "estimate", "wbic_command", "user", "cmd", "command", "modified", "plan", "plan_vec",
                     "body_plan", "feet_plan", "memory", "faults", "mpc_forces", "schedule", "contact_schedule",
                     "assist", "assistant", "state", "x_cmd", "mc", "fc", "gc", "pc"}


def bare_indices(path: Path) -> list[str]:
    """Subscripts of a port vector (by its name) whose index is only numbers: `est[6]`, `cmd[3:5]`."""
    src = path.read_text()
    out = []
    for node in ast.walk(ast.parse(src)):
        if (isinstance(node, ast.Subscript) and isinstance(node.value, ast.Name) and node.value.id in PORT_VECTOR_NAMES
                and any(isinstance(n, ast.Constant) and type(n.value) is int for n in ast.walk(node.slice))
                and not any(isinstance(n, (ast.Name, ast.Attribute)) for n in ast.walk(node.slice))):
            out.append(f"{path.name}:{node.lineno}: {ast.get_source_segment(src, node)}")
    return out


class NamedIndicesTest(unittest.TestCase):
    def test_no_bare_index_into_a_port_vector(self):
        files = [f for pkg in CONTROLLER for f in sorted((ROOT / "hybrid_drake" / pkg).glob("*.py"))]
        self.assertGreater(len(files), 20)
        self.assertEqual([b for f in files for b in bare_indices(f)], [])

    def test_the_check_sees_one(self):
        with tempfile.TemporaryDirectory() as tmp:
            f = Path(tmp) / "k.py"
            f.write_text("def k(est, state, E):\n    return est[6:10], est[E.qw], state[3 * 2 + 1], state[E.x + 2]\n")
            self.assertEqual(len(bare_indices(f)), 2)


class ConfigTreeTest(unittest.TestCase):
    def test_one_tree_with_every_section(self):
        cfg = load_controller_config("wheeled_mini_cheetah")
        names = {f.name for f in dataclasses.fields(cfg)}
        for section in ("rates", "gains", "hold", "input_modifier", "estimator", "planner", "footstep", "mpc", "wbic",
                        "assistant", "jump"):
            self.assertIn(section, names)


if __name__ == "__main__":
    unittest.main()
