"""`hybrid-drake view`: a live session in Meshcat, driven from the browser.

The scenario's timeline plays, then the robot stays alive under the page's controls until
Ctrl-C or `--duration`. Paced at real time when the simulation can keep up; the page says
when it cannot. `--record DIR` writes what `run` writes plus the session as a scenario.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from pathlib import Path

from pydrake.geometry import Meshcat
from pydrake.systems.analysis import Simulator

from hybrid_drake.app.live_markers import ROOT as MARKERS_ROOT
from hybrid_drake.app.live_markers import StatusPanel, add_live_markers, follow_camera
from hybrid_drake.app.outputs import staged_output
from hybrid_drake.app.run import Prepared, make_simulator, prepare, write_outputs
from hybrid_drake.app.session_record import RECORDED_YAML, recorded_scenario, write_recorded_scenario
from hybrid_drake.app.teleop import RESET_BUTTON, MeshcatTeleop
from hybrid_drake.config.scenario import Expect, load_scenario
from hybrid_drake.diagrams.simulation import Simulation, build_simulation
from hybrid_drake.sim.plant import initial_state

CHUNK_S = 0.1  # simulated seconds between looks at the page's reset button and the pace
LIVE_LOG_PERIOD_S = 0.25  # without --record the logs are not needed: keep a long session small
STATUS_ROWS = ("mode", "v_cmd", "yaw", "v_est", "pace", "clock")  # the steadiest lines first: fewer redraws


class Pace:
    """The real-time factor over the last few wall seconds, and what to say about it."""

    def __init__(self, window_s: float = 3.0):
        self._window, self._samples = window_s, []

    def add(self, wall: float, sim_t: float) -> float | None:
        self._samples = [s for s in self._samples if wall - s[0] <= self._window] + [(wall, sim_t)]
        (w0, t0), (w1, t1) = self._samples[0], self._samples[-1]
        return (t1 - t0) / (w1 - w0) if w1 - w0 > 0.5 and t1 >= t0 else None

    @staticmethod
    def text(rate: float | None) -> str:
        if rate is None:
            return ""
        if rate < 0.95:
            return f"SLOW: {rate:.2f}x real time (can't keep up)"
        return f"real time ({rate:.2f}x)"


def _add_parts(p: Prepared, meshcat: Meshcat, status: StatusPanel, record: bool) -> tuple[Simulation, MeshcatTeleop]:
    parts: dict[str, MeshcatTeleop] = {}

    def pushes(builder, plant):  # called first by build_simulation: the teleop is made here
        state = plant.get_state_output_port(plant.GetBodyByName(p.robot.params.base_link).model_instance())
        teleop = builder.AddNamedSystem("meshcat_teleop", MeshcatTeleop(meshcat, p.scenario.commands, state.size()))
        builder.Connect(state, teleop.GetInputPort("plant_state"))
        parts["teleop"] = teleop
        return teleop.GetOutputPort("push_wrench")

    def markers(builder, controller, plant, instance):
        add_live_markers(builder, controller, plant, instance, meshcat, status, p.config.mpc.horizon_steps)

    sim = build_simulation(p.scenario, p.robot, p.config, meshcat=meshcat,
                           log_period=0.002 if record else LIVE_LOG_PERIOD_S,
                           command_source=lambda builder: parts["teleop"].GetOutputPort("user_command"),
                           push_source=pushes, add_extras=markers)
    return sim, parts["teleop"]


def _reset(simulator: Simulator, sim: Simulation, p: Prepared, teleop: MeshcatTeleop) -> None:
    """Back to the scenario's start: time 0, the robot folded, the timeline from its first entry."""
    context = simulator.get_mutable_context()
    context.SetTimeStateAndParametersFrom(sim.diagram.CreateDefaultContext())
    initial_state(sim.plant, sim.plant.GetMyMutableContextFromRoot(context), p.robot)
    teleop.reset(teleop.GetMyMutableContextFromRoot(context))
    sim.log.clear(context)
    if sim.visualizer is not None and sim.meshcat is not None:
        sim.visualizer.DeleteRecording()
    simulator.Initialize()


def view_scenario(scenario: str, overrides=(), duration: float | None = None, meshcat: Meshcat | None = None,
                  record: str | Path | None = None) -> int:
    """Runs until `duration` simulated seconds (forever when None) or Ctrl-C; with `record`, writes
    the session's outputs there afterwards."""
    p = prepare(scenario, overrides)
    meshcat = meshcat or Meshcat()
    status = StatusPanel(meshcat, STATUS_ROWS)
    sim, teleop = _add_parts(p, meshcat, status, record is not None)
    simulator = make_simulator(sim, p.robot)
    simulator.set_target_realtime_rate(1.0)
    if record is not None:
        sim.visualizer.StartRecording(set_transforms_while_recording=True)
    follow_camera(meshcat, [0.0, 0.0, 0.3])
    print(f"Meshcat: {meshcat.web_url()}  (open it in a browser; Ctrl-C stops)", flush=True)
    end = math.inf if duration is None else duration
    timeline_end = max([c.t for c in p.scenario.commands], default=0.0)
    pace, resets = Pace(), meshcat.GetButtonClicks(RESET_BUTTON)
    start = time.perf_counter()
    try:
        while simulator.get_context().get_time() < end:
            # Pace each chunk from its own start: after a slow stretch (the stand-up's first MPC
            # programs, a busy machine) the Simulator would otherwise run flat out until simulated
            # time caught up with the wall clock, seconds of the session gone past before a person
            # (or the browser test) could touch a control.
            simulator.ResetStatistics()
            simulator.AdvanceTo(min(end, simulator.get_context().get_time() + CHUNK_S))
            clicks = meshcat.GetButtonClicks(RESET_BUTTON)
            if clicks > resets:
                resets = clicks
                _reset(simulator, sim, p, teleop)
                start = time.perf_counter()
            sim_t = simulator.get_context().get_time()
            status.set("clock", f"t {sim_t:.1f} s, {'timeline' if sim_t < timeline_end else 'browser'} drives")
            status.set("pace", Pace.text(pace.add(time.perf_counter(), sim_t)))
            status.flush()
    except KeyboardInterrupt:
        print("stopped", flush=True)
    if record is not None:
        _write_record(Path(record), p, list(overrides), sim, simulator, time.perf_counter() - start)
    return 0


def _write_record(out: Path, p: Prepared, overrides: list[str], sim: Simulation, simulator: Simulator,
                  wall: float) -> None:
    """What `run` writes, for the session as it went, plus session.yaml that replays it."""
    context = simulator.get_context()
    t_end = context.get_time()
    name = f"{p.scenario.name}_session"
    session = Prepared(replace(p.scenario, name=name, duration=t_end, expect=Expect()), p.robot, p.config, p.source)
    sim.meshcat.Delete(MARKERS_ROOT)  # drawn live, not recorded: the replay would show them frozen
    with staged_output(out) as stage:
        write_outputs(stage, session, sim, context, wall, overrides)
        logs = sim.log.collect(context)
        data = recorded_scenario(p.source, overrides, name, t_end, logs)
        write_recorded_scenario(stage / RECORDED_YAML, data)
        load_scenario(stage / RECORDED_YAML)  # what `run` will do with it: fail here, not there
    print(f"session recorded in {out}/ (metrics.json, log.npz, plots.png, replay.html, {RECORDED_YAML}); "
          f"replay: hybrid-drake run {out / RECORDED_YAML}", flush=True)
