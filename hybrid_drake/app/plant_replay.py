"""The plant's CPU in a closed-loop run's own contacts, for the budget (issue 10): the run's plant
commands recorded at every plant step, then replayed into the plant and its sensors alone.

The plant alone with a constant pose (`bench.bench_plant_only`) stands still on four wheels: fewer
contact changes and solver iterations than a trot, so it reads low, and the budget's framework row
took the difference. Here the closed loop runs once with two per-step loggers on the plant's command
inputs (the drives' desired state and the feedforward torque). Drake's Simulator publishes per step
at the end of each step, at the new time and before that time's updates, so the sample at a plant
step's own time is the value that step uses (every controller stage runs between two plant steps).
The replay feeds those values through zero-order holds into the same plant, sensors and pushes,
from the same initial state: its state trajectory is the closed loop's, bit for bit (`exact` says
so: the replay's final state is compared), and its CPU time is the plant's and Drake's sensors' in
that run.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from hybrid_drake.app.budget import BlockTimer
from hybrid_drake.sim.disturbances import Pushes
from hybrid_drake.sim.plant import add_obstacles, add_plant, add_sensors, initial_state, set_friction, set_joint_gains


@dataclass
class Recording:
    times: np.ndarray  # plant step times t_j = j h, j = 0..M-1
    desired: np.ndarray  # (M, 2n): the desired state each step used
    torque: np.ndarray  # (M, n): the feedforward torque each step used
    final_state: np.ndarray  # the plant's state at the end of the run


def inputs_at_steps(sample_times: np.ndarray, samples: np.ndarray, step_times: np.ndarray) -> np.ndarray:
    """(M, k): for each plant step time the last logged sample at or before it: a per-step log is
    taken at the end of each simulator step, before the updates at that time (the step at 0 takes
    Initialize's). `step_times` are the plant's own event times, j h, compared exactly: the sensors' 2 ms
    events land 1 ulp after some of them (150 x 0.002 > 300 x 0.001) and are steps of their own."""
    idx = np.searchsorted(sample_times, step_times, side="right") - 1  # exact: an event 1 ulp later is another step
    return samples[:, np.maximum(idx, 0)].T


def record(p, sim_s: float) -> Recording:
    """The closed loop (`simulation.build_simulation`, as `run` builds it) for `sim_s` s, logging the
    plant's two command inputs at the end of every simulator step."""
    from hybrid_drake.app.run import make_simulator
    from hybrid_drake.diagrams.simulation import LOG_PERIOD, build_simulation

    loggers = {}

    def add_taps(builder: DiagramBuilder, controller, plant, instance) -> None:
        drives = builder.GetSubsystemByName("drive_gains")
        loggers["desired"] = LogVectorOutput(drives.GetOutputPort("plant_desired_state"), builder, 0.0)
        loggers["torque"] = LogVectorOutput(controller.GetOutputPort("joint_feedforward_torque"), builder, 0.0)

    sim = build_simulation(p.scenario, p.robot, p.config, log_period=LOG_PERIOD, add_extras=add_taps)
    simulator = make_simulator(sim, p.robot)
    simulator.AdvanceTo(sim_s)
    context = simulator.get_context()
    h = sim.plant.time_step()
    steps = np.arange(int(np.ceil(sim_s / h - 1e-9))) * h
    logs = {k: v.FindLog(context) for k, v in loggers.items()}
    plant_context = sim.plant.GetMyContextFromRoot(context)
    return Recording(steps, inputs_at_steps(logs["desired"].sample_times(), logs["desired"].data(), steps),
                     inputs_at_steps(logs["torque"].sample_times(), logs["torque"].data(), steps),
                     sim.plant.GetPositionsAndVelocities(plant_context).copy())


def _hold(builder: DiagramBuilder, times: np.ndarray, values: np.ndarray):
    """A zero-order hold that gives step j's value from halfway between steps j-1 and j. A hold of N
    samples has N - 1 pieces (past its last break it keeps the last piece's value), so the last
    sample is given twice, with a break after the last step."""
    h = times[1] - times[0] if len(times) > 1 else 1.0
    breaks = np.concatenate([[times[0]], times[1:] - 0.5 * h, [times[-1] + 0.5 * h]])
    samples = np.vstack([values, values[-1:]])
    return builder.AddSystem(TrajectorySource(PiecewisePolynomial.ZeroOrderHold(breaks, samples.T)))


def replay(p, rec: Recording, sim_s: float) -> dict:
    """{cpp_ms_per_sim_s, cpu_ms_per_sim_s, exact, max_state_error}: the plant and Drake's sensors fed
    the recorded commands; cpp is the CPU time less the Python sensors' and pushes' (timed as in the budget)."""
    timer = BlockTimer()
    with timer.instrument():
        builder = DiagramBuilder()
        plant, scene_graph, instance = add_plant(builder, p.scenario.plant, p.robot)
        add_obstacles(plant, p.scenario.terrain, p.scenario.plant.friction)
        set_joint_gains(plant, p.robot, p.config)
        plant.Finalize()
        set_friction(plant, scene_graph, p.scenario.plant.friction)
        add_sensors(builder, plant, p.robot, 1.0 / p.config.rates.estimator_hz, p.scenario.seed, p.scenario.sensors)
        builder.Connect(_hold(builder, rec.times, rec.desired).get_output_port(),
                        plant.get_desired_state_input_port(instance))
        builder.Connect(_hold(builder, rec.times, rec.torque).get_output_port(),
                        plant.get_actuation_input_port(instance))
        if p.scenario.disturbances:  # as the closed loop applies them (a function of time)
            pushes = builder.AddNamedSystem("pushes", Pushes(plant.GetBodyByName(p.robot.params.base_link).index(),
                                                             p.scenario.disturbances))
            builder.Connect(pushes.get_output_port(), plant.get_applied_spatial_force_input_port())
        diagram = builder.Build()
    simulator = Simulator(diagram)
    plant_context = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    initial_state(plant, plant_context, p.robot)
    simulator.Initialize()
    for key in timer.seconds:
        timer.seconds[key] = 0.0
    start = time.process_time()
    simulator.AdvanceTo(sim_s)
    cpu = time.process_time() - start
    python_s = sum(timer.seconds.values())  # the Python sensors and pushes: rows of their own in the budget
    error = float(np.max(np.abs(plant.GetPositionsAndVelocities(plant_context) - rec.final_state)))
    return {"cpp_ms_per_sim_s": (cpu - python_s) / sim_s * 1e3, "cpu_ms_per_sim_s": cpu / sim_s * 1e3,
            "exact": error == 0.0, "max_state_error": error}


def plant_in_loop(p, sim_s: float) -> dict:
    """The plant's and Drake's sensors' CPU per simulated second in `p`'s closed loop over `sim_s` s."""
    return replay(p, record(p, sim_s), sim_s)
