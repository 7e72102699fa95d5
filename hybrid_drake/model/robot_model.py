"""The robot as the controller sees it: params YAML + the URDF read through pinocchio.

Everything physical (masses, inertias, link lengths, hip positions, limits, rotor
inertias, the tire's a_end and b_end) comes from the URDF; `params.yaml` holds only what a
URDF cannot say.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path

import numpy as np
import pinocchio as pin

from hybrid_drake.config.resources import robot_dir
from hybrid_drake.config.scenario import TIRE_COLLISIONS
from hybrid_drake.config.typed_yaml import ConfigError, load_file
from hybrid_drake.model.kinematics import LegGeometry

DRAKE_NS = "{http://drake.mit.edu}"
TIRE_DIGITS = 6  # a_end, b_end read to 1 um: generate.py writes the mesh to 0.1 um


@dataclass
class RobotParams:
    """models/<robot>/params.yaml."""

    urdf: str
    scene: str
    base_link: str
    leg_order: list[str]
    joint_suffixes: list[str]
    joint_directions: list[int]
    default_height: float  # m, default pose height p_def
    rest_pose: list[float]  # rad, (abad, hip, knee) of the folded start pose
    hall_pulses_per_rev: int
    imu_frame: str
    # The plant's URDF per tire collision geometry (PlantConfig.tire_collision), same folder.
    tire_collisions: dict[str, str] = field(default_factory=dict)

    def check(self) -> list[tuple[str, str]]:
        out = []
        if len(self.leg_order) != 4:
            out.append(("leg_order", "needs 4 legs"))
        if len(self.joint_suffixes) != 4:
            out.append(("joint_suffixes", "needs abad, hip, knee and wheel"))
        if self.joint_directions != [1, 1, 1, 1]:
            out.append(("joint_directions", "only [1, 1, 1, 1] is supported: kinematics.py implements Eq. 4.4 "
                                            "with the URDF's axes as they are"))
        if len(self.rest_pose) != 3:
            out.append(("rest_pose", "needs (abad, hip, knee)"))
        if self.hall_pulses_per_rev <= 0:
            out.append(("hall_pulses_per_rev", "must be positive"))
        bad = sorted(set(self.tire_collisions) - set(TIRE_COLLISIONS))
        if bad:
            out.append(("tire_collisions", f"keys must be among {list(TIRE_COLLISIONS)}, got {bad}"))
        return out


@dataclass
class RobotModel:
    """One robot: its folder, params, pinocchio model and derived leg geometry."""

    name: str
    folder: Path
    params: RobotParams
    pin_model: pin.Model = field(repr=False)

    @classmethod
    def load(cls, name: str) -> RobotModel:
        folder = robot_dir(name)
        params = load_file(RobotParams, folder / "params.yaml")
        urdf = folder / params.urdf
        # Pinocchio needs the kinematics and inertias only; the collision geometry is Drake's (a
        # spheroid tire is a drake:ellipsoid, which urdfdom does not know and complains about).
        root = ET.parse(urdf).getroot()
        for link in root.iter("link"):
            for collision in link.findall("collision"):
                link.remove(collision)
        model = pin.buildModelFromXML(ET.tostring(root, encoding="unicode"), pin.JointModelFreeFlyer())
        _set_armature(model, urdf)
        return cls(name, folder, params, model)

    @property
    def urdf_path(self) -> Path:
        return self.folder / self.params.urdf

    def plant_urdf(self, tire: str) -> Path:
        """The URDF the plant loads for tire collision geometry `tire` (params.yaml tire_collisions)."""
        if tire not in self.params.tire_collisions:
            raise ConfigError(self.folder / "params.yaml", "tire_collisions",
                              f"robot {self.name} has no {tire!r} tire; it has {sorted(self.params.tire_collisions)}")
        return self.folder / self.params.tire_collisions[tire]

    def with_tire(self, tire: str) -> RobotModel:
        """This robot read from its `tire` URDF (the same physics; for checks of that URDF's tire)."""
        params = replace(self.params, urdf=self.plant_urdf(tire).name)
        return replace(self, params=params, pin_model=self.pin_model)

    @property
    def scene_path(self) -> Path:
        return self.folder / self.params.scene

    @property
    def legs(self) -> list[str]:
        return list(self.params.leg_order)

    @property
    def joint_names(self) -> list[str]:
        """All 16 actuated joints, leg-major: FR_abad, FR_hip, FR_knee, FR_wheel, FL_abad, ..."""
        return [f"{leg}_{s}" for leg in self.legs for s in self.params.joint_suffixes]

    @property
    def leg_joint_names(self) -> list[str]:
        return [f"{leg}_{s}" for leg in self.legs for s in self.params.joint_suffixes[:3]]

    @property
    def wheel_joint_names(self) -> list[str]:
        return [f"{leg}_{self.params.joint_suffixes[3]}" for leg in self.legs]

    @cached_property
    def total_mass(self) -> float:
        return float(pin.computeTotalMass(self.pin_model))

    def _joint(self, name: str):
        jid = self.pin_model.getJointId(name)
        if jid >= self.pin_model.njoints:
            raise KeyError(f"joint {name} not in {self.urdf_path}")
        return jid

    @cached_property
    def leg_geometry(self) -> LegGeometry:
        """Hip positions and link lengths of Eq. 4.4, from the URDF joint placements."""
        abad, hip, knee, wheel = self.params.joint_suffixes
        m = self.pin_model
        offsets, l1, l2, l3 = [], [], [], []
        for leg in self.legs:
            p_abad = m.jointPlacements[self._joint(f"{leg}_{abad}")].translation
            p_hip = m.jointPlacements[self._joint(f"{leg}_{hip}")].translation
            p_knee = m.jointPlacements[self._joint(f"{leg}_{knee}")].translation
            p_wheel = m.jointPlacements[self._joint(f"{leg}_{wheel}")].translation
            offsets.append(p_abad.copy())
            l1.append(p_hip[1] + p_knee[1] + p_wheel[1])
            l2.append(-p_knee[2])
            l3.append(-p_wheel[2])
        a_end, b_end = self.tire
        return LegGeometry(np.array(offsets), np.array(l1), np.array(l2), np.array(l3), a_end, b_end)

    @cached_property
    def tire(self) -> tuple[float, float]:
        """(a_end, b_end) of Figure 4.3, m, from the wheels' collision geometry (`_tire_of_link`):
        the controller's tire is the one the simulation rolls on."""
        wheel = self.params.joint_suffixes[3]
        root = ET.parse(self.urdf_path).getroot()
        children = {j.get("name"): j.find("child").get("link") for j in root.findall("joint")}
        links = {link.get("name"): link for link in root.findall("link")}
        tires = {leg: _tire_of_link(links[children[f"{leg}_{wheel}"]], self.urdf_path) for leg in self.legs}
        if len(set(tires.values())) != 1:
            raise ConfigError(self.urdf_path, "collision", f"the four tires differ (a_end, b_end): {tires}")
        return tires[self.legs[0]]

    def _limits(self, attr: str, names: list[str]) -> np.ndarray:
        vec = getattr(self.pin_model, attr)
        return np.array([vec[self._idx(n, attr)] for n in names])

    def _idx(self, name: str, attr: str) -> int:
        j = self.pin_model.joints[self._joint(name)]
        return j.idx_v if attr in ("effortLimit", "velocityLimit", "damping") else j.idx_q

    @cached_property
    def effort_limits(self) -> np.ndarray:
        """(16,) N m, joint order of `joint_names`."""
        return self._limits("effortLimit", self.joint_names)

    @cached_property
    def velocity_limits(self) -> np.ndarray:
        return self._limits("velocityLimit", self.joint_names)

    @cached_property
    def joint_damping(self) -> np.ndarray:
        """(16,) N m s/rad, the URDF's viscous joint damping (what the plant applies)."""
        return self._limits("damping", self.joint_names)

    @cached_property
    def leg_position_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper), each (4, 3) rad."""
        lo = self._limits("lowerPositionLimit", self.leg_joint_names).reshape(4, 3)
        hi = self._limits("upperPositionLimit", self.leg_joint_names).reshape(4, 3)
        return lo, hi

    def default_stance(self, height: float | None = None) -> np.ndarray:
        """Hip-frame touch-down points with each wheel under its hip at `height` (default p_def)."""
        h = self.params.default_height if height is None else height
        g = self.leg_geometry
        return np.stack([np.zeros(4), g.l1, np.full(4, -h)], axis=1)


def _set_armature(model: pin.Model, urdf: Path) -> None:
    """Reflected rotor inertia (rotor_inertia * gear_ratio^2) from the URDF's Drake tags."""
    root = ET.parse(urdf).getroot()
    for tr in root.iter("transmission"):
        joint = tr.find("joint").get("name")
        act = tr.find("actuator")
        rotor = act.find(f"{DRAKE_NS}rotor_inertia")
        gear = act.find(f"{DRAKE_NS}gear_ratio")
        if rotor is None or gear is None:
            continue
        jid = model.getJointId(joint)
        model.armature[model.joints[jid].idx_v] = float(rotor.get("value")) * float(gear.get("value")) ** 2


def tire_of_mesh(vertices: np.ndarray) -> tuple[float, float]:
    """(a_end, b_end) of a tire mesh in its wheel frame (spin axis y): a_end the largest radius
    about the axis, b_end the half width along it. For the torus of Figure 4.3 (tube radius
    b_end around a circle of radius a_end - b_end) these are exactly the figure's two radii."""
    a_end = round(float(np.hypot(vertices[:, 0], vertices[:, 2]).max()), TIRE_DIGITS)
    b_end = round(float(np.abs(vertices[:, 1]).max()), TIRE_DIGITS)
    return a_end, b_end


def _at_wheel_frame(element: ET.Element) -> bool:
    origin = element.find("origin")
    return origin is None or all(float(x) == 0.0 for key in ("xyz", "rpy") for x in origin.get(key, "").split())


def _torus_of(element: ET.Element, link: str, urdf: Path) -> tuple[float, float]:
    """(a_end, b_end) of the tire torus mesh of a visual or collision element at the wheel frame."""
    mesh = element.find("geometry/mesh")
    if not _at_wheel_frame(element) or mesh.get("scale", "1 1 1").split() != ["1", "1", "1"]:
        raise ConfigError(urdf, f"link {link}", "the tire mesh must sit at the wheel frame, unscaled")
    path = urdf.parent / mesh.get("filename")
    if not path.is_file():
        raise ConfigError(urdf, f"link {link}", f"tire mesh {mesh.get('filename')} not found beside the URDF")
    rows = [line.split()[1:4] for line in path.read_text().splitlines() if line.startswith("v ")]
    a_end, b_end = tire_of_mesh(np.array(rows, dtype=float))
    if not 0.0 < b_end <= a_end:
        raise ConfigError(path, "v", f"a tire needs 0 < b_end <= a_end (Figure 4.3), got {a_end}, {b_end}")
    return a_end, b_end


def _tire_of_link(link: ET.Element, urdf: Path) -> tuple[float, float]:
    """(a_end, b_end) from the wheel link's one collision geometry (generate.py `tire_collision`):
    the torus mesh itself (a convex hull), or a spheroid fitted to the torus of the link's visual
    mesh, which gives the radii; the spheroid must then have the semi-axis a_end in the wheel plane
    (x, z) and one between b_end and a_end along the axle y."""
    name = link.get("name")
    collisions = list(link.iter("collision"))
    if len(collisions) != 1:
        raise ConfigError(urdf, f"link {name}", "a wheel link needs one collision geometry (the tire)")
    if collisions[0].find("geometry/mesh") is not None:
        return _torus_of(collisions[0], name, urdf)
    spheroid = collisions[0].find(f"geometry/{DRAKE_NS}ellipsoid")
    visuals = [v for v in link.iter("visual") if v.find("geometry/mesh") is not None]
    if spheroid is None or not _at_wheel_frame(collisions[0]) or len(visuals) != 1:
        raise ConfigError(urdf, f"link {name}", "the tire is a torus mesh (convex hull) or a drake:ellipsoid at the "
                                                "wheel frame fitted to the link's visual torus mesh")
    a_end, b_end = _torus_of(visuals[0], name, urdf)
    ax, ay, az = (float(spheroid.get(k)) for k in ("a", "b", "c"))
    tol = 10.0**-TIRE_DIGITS
    if abs(ax - a_end) > tol or abs(az - a_end) > tol or not b_end <= ay <= a_end:
        raise ConfigError(urdf, f"link {name}", f"the tire spheroid ({ax}, {ay}, {az}) must have semi-axes a_end "
                                                f"{a_end} in the wheel plane (x, z) and one in [b_end {b_end}, a_end] "
                                                "along the axle y")
    return a_end, b_end
