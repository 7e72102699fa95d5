"""What the controller is doing, drawn in Meshcat: reaction forces, contacts, footholds, velocities.

`LiveMarkers` only reads the controller's exported ports (and the plant's state, for the camera)
in a publish event; it changes nothing in the diagram it watches. `StatusPanel` writes lines of
text into the page's control panel (Drake's Meshcat has no text primitive, so each line is a
button whose label is the text).
"""

from __future__ import annotations

import numpy as np
from pydrake.geometry import Cylinder, Meshcat, Rgba, Sphere
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Context, Diagram, DiagramBuilder, EventStatus, LeafSystem

from hybrid_drake.control.arbiter import MODES
from hybrid_drake.model.commands import MODIFIED_COMMAND_SIZE, ModifiedCommand
from hybrid_drake.model.estimated_state import CONTACT_POINTS, ESTIMATE_SIZE, LEGS, EstimatedState
from hybrid_drake.model.plan_ports import (
    MPC_FORCES_SIZE,
    MPC_STATUS,
    STATE_SIZE,
    WBIC_COMMAND_SIZE,
    WBIC_FORCES,
    X_P,
    BodyPlan,
    FeetPlan,
)

ROOT = "/hybrid_drake"
FORCE_SCALE_M_PER_N = 0.006  # a standing leg (about 30 N) draws about 0.18 m
# The MPC's arrow is a wide translucent sheath around the WBIC's thin one: both stay visible when equal.
ARROW_RADIUS_M = {"mpc": 0.016, "wbic": 0.007}
FORCE_COLOURS = {"mpc": Rgba(0.95, 0.1, 0.05, 0.45), "wbic": Rgba(0.1, 0.3, 0.95, 1.0)}
CONTACT_RGBA = {True: [0.1, 0.85, 0.2, 1.0], False: [1.0, 0.6, 0.0, 1.0]}
LEG_RGBA = (Rgba(0.9, 0.2, 0.6, 1), Rgba(0.2, 0.7, 0.9, 1), Rgba(0.6, 0.3, 0.9, 1), Rgba(0.9, 0.8, 0.1, 1))
CAMERA_OFFSET_M = np.array([-0.44, -0.84, 0.36])  # behind, right, 1 m: the robot fills much of the view
INPUTS = ("estimated_state", "mpc_forces", "wbic_command", "contact_schedule", "feet_plan", "body_plan",
          "controller_mode", "modified_command")
FOLLOW_SLIDER = "camera follows the robot (1 on, 0 off)"


def follow_camera(meshcat: Meshcat, base_xyz: np.ndarray) -> None:
    """The camera at a fixed offset from the base, looking at it."""
    target = np.array([base_xyz[0], base_xyz[1], max(0.15, float(base_xyz[2]) - 0.1)])
    meshcat.SetCameraPose(target + CAMERA_OFFSET_M, target)


def cylinder_between(p0: np.ndarray, p1: np.ndarray, radius: float) -> np.ndarray:
    """The 4x4 transform that stretches a unit cylinder (radius 1, length 1 along z, centred) from p0 to p1."""
    d = p1 - p0
    length = float(np.linalg.norm(d))
    z = d / length if length > 1e-9 else np.array([0.0, 0.0, 1.0])
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    X = np.eye(4)
    X[:3, :3] = np.column_stack([x * radius, y * radius, z * max(length, 1e-6)])
    X[:3, 3] = 0.5 * (p0 + p1)
    return X


class StatusPanel:
    """Named lines of text at the bottom of the control panel; only redrawn when one changed."""

    def __init__(self, meshcat: Meshcat, rows: tuple[str, ...]):
        self._meshcat, self._rows = meshcat, rows
        self._text = dict.fromkeys(rows, "")
        self._shown: list[str] = []

    def set(self, row: str, text: str) -> None:
        self._text[row] = text

    def flush(self) -> None:
        labels = [self._text[r] for r in self._rows if self._text[r]]
        labels = [label + " " * k for k, label in enumerate(labels)]  # labels must be unique
        if labels == self._shown:
            return
        # Buttons append at the end of the panel, so lines from the first changed one on are redrawn;
        # the others (and the controls above) are left alone, so the page's DOM changes as little as it can.
        first = next((k for k, (a, b) in enumerate(zip(labels, self._shown, strict=False)) if a != b),
                     min(len(labels), len(self._shown)))
        for label in self._shown[first:]:
            self._meshcat.DeleteButton(label)
        for label in labels[first:]:
            self._meshcat.AddButton(label)
        self._shown = labels


class LiveMarkers(LeafSystem):
    """Publishes the controller's view into Meshcat at `period` (simulated seconds).

    Input ports: estimated_state, mpc_forces, wbic_command, contact_schedule, feet_plan, body_plan,
    controller_mode and modified_command of the controller diagram (INPUTS); plant_state (the robot's) for the camera.
    Red arrows: the MPC's reaction forces (Eq. 5.40's first step); blue: the WBIC's refined ones.
    Discs under the wheels: green in planned contact, orange in swing. Lines: each foot's planned
    position over the MPC horizon; balls in the leg's colour: the next foothold of a swinging leg.
    """

    def __init__(self, meshcat: Meshcat, status: StatusPanel, horizon: int, plant_state_size: int,
                 period: float = 1.0 / 15.0):
        super().__init__()
        self._meshcat, self._status, self._n = meshcat, status, horizon
        sizes = {"estimated_state": ESTIMATE_SIZE, "mpc_forces": MPC_FORCES_SIZE, "wbic_command": WBIC_COMMAND_SIZE,
                 "contact_schedule": 8, "feet_plan": FeetPlan.size(horizon), "body_plan": BodyPlan.size(horizon),
                 "controller_mode": 1, "modified_command": MODIFIED_COMMAND_SIZE, "plant_state": plant_state_size}
        for name, size in sizes.items():
            self.DeclareVectorInputPort(name, size)
        self.DeclarePeriodicPublishEvent(period, 0.0, self._publish)
        meshcat.AddSlider(FOLLOW_SLIDER, 0, 1, 1, 1)
        for kind, rgba in FORCE_COLOURS.items():
            for leg in LEGS:
                meshcat.SetObject(f"{ROOT}/{kind}_force/{leg}", Cylinder(1.0, 1.0), rgba)
        for leg, rgba in zip(LEGS, LEG_RGBA, strict=True):
            # a disc under the wheel (a sphere would hide inside the tyre)
            meshcat.SetObject(f"{ROOT}/contact/{leg}", Cylinder(0.075, 0.004), Rgba(*CONTACT_RGBA[True]))
            meshcat.SetObject(f"{ROOT}/foothold/{leg}", Sphere(0.025), rgba)

    def _in(self, context: Context, name: str) -> np.ndarray:
        return self.GetInputPort(name).Eval(context)

    def _publish(self, context: Context) -> EventStatus:
        mc = self._meshcat
        est = EstimatedState(self._in(context, "estimated_state"))
        cps = self._in(context, "estimated_state")[CONTACT_POINTS].reshape(4, 3)
        forces = {"mpc": self._in(context, "mpc_forces")[:MPC_STATUS].reshape(4, 3),
                  "wbic": self._in(context, "wbic_command")[WBIC_FORCES:WBIC_COMMAND_SIZE].reshape(4, 3)}
        contact = self._in(context, "contact_schedule")[:4] > 0.5
        for kind, f in forces.items():
            for k, leg in enumerate(LEGS):
                mc.SetTransform(f"{ROOT}/{kind}_force/{leg}",
                                cylinder_between(cps[k], cps[k] + FORCE_SCALE_M_PER_N * f[k], ARROW_RADIUS_M[kind]))
        feet = FeetPlan.unpack(self._in(context, "feet_plan"), self._n)
        plan = BodyPlan.unpack(self._in(context, "body_plan"), self._n)
        body = plan.x_ref[:, X_P:X_P + 3] if plan.x_ref.shape[1] == STATE_SIZE else np.zeros((self._n, 3))
        for k, leg in enumerate(LEGS):
            mc.SetTransform(f"{ROOT}/contact/{leg}", _translation(cps[k] + [0.0, 0.0, 0.003]))
            mc.SetProperty(f"{ROOT}/contact/{leg}", "color", CONTACT_RGBA[bool(contact[k])])
            path = body + feet.p_ref[:, k, :]
            if np.any(body[:, 2] > 0.05):  # a plan exists (the locomotion controller has started)
                mc.SetLine(f"{ROOT}/foot_path/{leg}", path.T, 2.0, LEG_RGBA[k])
            touchdown = [j for j in range(1, self._n) if plan.s_ref[j, k] > 0.5 and plan.s_ref[j - 1, k] < 0.5]
            show = not contact[k] and bool(touchdown) and np.any(body[:, 2] > 0.05)
            mc.SetProperty(f"{ROOT}/foothold/{leg}", "visible", show)
            if show:
                p = path[touchdown[0]].copy()
                p[2] = max(p[2], 0.025)
                mc.SetTransform(f"{ROOT}/foothold/{leg}", _translation(p))
        base = self._in(context, "plant_state")[4:7]
        if mc.GetSliderValue(FOLLOW_SLIDER) > 0.5:
            follow_camera(mc, base)
        self._show_text(context, est, contact)
        return EventStatus.Succeeded()

    def _show_text(self, context: Context, est: EstimatedState, contact: np.ndarray) -> None:
        cmd = ModifiedCommand(self._in(context, "modified_command"))  # what the controller tracks
        c, s = np.cos(est.yaw), np.sin(est.yaw)
        vx, vy = c * est.vx + s * est.vy, -s * est.vx + c * est.vy  # into the yaw frame, as commanded
        mode = MODES[int(self._in(context, "controller_mode")[0])]
        # Short rows: the control panel is about 30 characters wide.
        self._status.set("v_cmd", f"v cmd {cmd.v_drive_x + cmd.v_step_x:+.2f} {cmd.v_drive_y + cmd.v_step_y:+.2f} m/s")
        self._status.set("v_est", f"v est {vx:+.2f} {vy:+.2f} m/s")
        self._status.set("yaw", f"yaw rate cmd {cmd.v_yaw:+.2f} est {est.wz_G:+.2f}")
        stance = " ".join(leg for leg, c in zip(LEGS, contact, strict=True) if c) or "none"
        self._status.set("mode", f"{mode}, stance: {stance}")
        self._status.flush()


def _translation(p: np.ndarray) -> np.ndarray:
    X = np.eye(4)
    X[:3, 3] = p
    return X


def add_live_markers(builder: DiagramBuilder, controller: Diagram, plant: MultibodyPlant, instance,
                     meshcat: Meshcat, status: StatusPanel, horizon: int) -> LiveMarkers:
    """Adds the markers and connects them to the controller's exported ports and the robot's state."""
    state = plant.get_state_output_port(instance)
    markers = builder.AddNamedSystem("live_markers", LiveMarkers(meshcat, status, horizon, state.size()))
    for name in INPUTS:
        builder.Connect(controller.GetOutputPort(name), markers.GetInputPort(name))
    builder.Connect(state, markers.GetInputPort("plant_state"))
    return markers
