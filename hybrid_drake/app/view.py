"""`hybrid-drake view`: the scenario's world live in Meshcat, driven from the browser."""

from __future__ import annotations

import math

import numpy as np
from pydrake.geometry import Meshcat

from hybrid_drake.app.run import aim_camera, make_simulator, prepare
from hybrid_drake.app.teleop import MeshcatTeleop
from hybrid_drake.diagrams.simulation import build_simulation
from hybrid_drake.planning.command_source import command_at


def view_scenario(scenario: str, overrides=(), duration: float | None = None, meshcat: Meshcat | None = None) -> int:
    """Runs in real time until `duration` simulated seconds (forever when None) or Ctrl-C."""
    p = prepare(scenario, overrides)
    meshcat = meshcat or Meshcat()
    initial = command_at(p.scenario.commands, 0.0)

    def teleop(builder):
        return builder.AddNamedSystem("meshcat_teleop", MeshcatTeleop(meshcat, initial)).get_output_port()

    sim = build_simulation(p.scenario, p.robot, p.config, meshcat=meshcat, command_source=teleop)
    simulator = make_simulator(sim, p.robot)
    simulator.set_target_realtime_rate(1.0)
    aim_camera(meshcat, np.array([[-1.0, -1.0, 0.0], [1.0, 1.0, 0.0]]))
    print(f"Meshcat: {meshcat.web_url()}  (open it in a browser; Ctrl-C stops)", flush=True)
    end = math.inf if duration is None else duration
    try:
        while simulator.get_context().get_time() < end:
            simulator.AdvanceTo(min(end, simulator.get_context().get_time() + 0.1))
    except KeyboardInterrupt:
        print("stopped")
    return 0
