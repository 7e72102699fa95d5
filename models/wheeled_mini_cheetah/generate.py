"""Writes wheeled_mini_cheetah.urdf (hull tires), wheeled_mini_cheetah_spheroid.urdf and wheel.obj
from the figures below.

Run `python models/wheeled_mini_cheetah/generate.py` after changing a figure; the
hull URDF is the model of record that the simulation and the controller read; the spheroid one
differs only in the tires' collision elements. Every
figure names its source (see README.md beside this file).
"""

from __future__ import annotations

import math
from functools import cache
from pathlib import Path

HERE = Path(__file__).resolve().parent

TOTAL_MASS = 12.5  # kg, thesis ch. 6 / 4.1
# Tire geometry of Figure 4.3, written only into the torus wheel.obj (the collision spheroid, when
# chosen, is fitted to it) and the wheel inertia: the controller reads a_end and b_end back from the
# wheel link (RobotModel.tire).
A_END = 0.05  # wheel radius, thesis 4.2
B_END = 0.02  # tire (rim rounding) radius: thesis leaves it open; 40 mm wide tire
# Tire collision geometry (issue 10; measured cost, errors and scenario results: README.md), one
# URDF per choice, the same in every other element; the scenario key `plant.tire_collision` (and
# the hardware config's `virtual.plant.tire_collision`) picks one, params.yaml `tire_collisions` names them:
# "hull": the torus wheel.obj as a Drake convex hull (1632 hull vertices, about 140 ms of CPU per
#   simulated second), the geometry every scenario's results were made with: the model of record.
# "spheroid": one Drake ellipsoid about the spin axis y with the wheel radius a_end in the wheel
#   plane (round as it rolls, costs what a sphere costs) and a half width along the axle,
#   `tire_spheroid_axis()`, fitted to the torus of Figure 4.3 so that its lowest point over flat
#   ground stays closest to the torus's over the abad range.
TIRE_URDFS = {"hull": "wheeled_mini_cheetah.urdf", "spheroid": "wheeled_mini_cheetah_spheroid.urdf"}
TIRE_COLLISIONS = tuple(TIRE_URDFS)
TIRE_FIT_SAMPLES = 801  # tilts over the abad range for the fit


# Cheetah-Software buildMiniCheetah (reference/mini_cheetah.md)
BODY_BOX = (0.38, 0.098, 0.10)
BODY_INERTIA_3P3KG = (11253e-6, 36203e-6, 42673e-6)
ABAD_LOCATION = (0.19, 0.049, 0.0)
ABAD_LINK = 0.062
HIP_LINK = 0.209
SHANK_LINK = 0.19  # thesis 4.2: the wheeled shank is 19 cm (Cheetah's knee link is 0.195)
KNEE_Y_OFFSET = 0.004
ABAD_MASS, ABAD_COM = 0.54, (0.0, 0.036, 0.0)
ABAD_I = ((381e-6, 58e-6, 0.45e-6), (58e-6, 560e-6, 0.95e-6), (0.45e-6, 0.95e-6, 444e-6))
HIP_MASS, HIP_COM = 0.634, (0.0, 0.016, -0.02)
# Cheetah-Software's Izz 408e-6 breaks the triangle inequality of principal moments
# (Drake rejects it as unphysical); raised to 520e-6, the least round value that passes.
HIP_I = ((1983e-6, 245e-6, 13e-6), (245e-6, 2103e-6, 1.5e-6), (13e-6, 1.5e-6, 520e-6))
# Knee link 0.064 kg, diag(6, 248, 245)e-6 rotated by Ry(pi/2) -> diag(245, 248, 6)e-6.
# The enhanced shank carries leg gain 0.39 kg - wheel 0.32 kg = 0.07 kg more (thesis 6);
# its inertia is scaled by the mass ratio.
SHANK_MASS = 0.064 + (0.39 - 0.32)
SHANK_COM = (0.0, 0.0, -0.061)
SHANK_I_DIAG = tuple(v * SHANK_MASS / 0.064 for v in (245e-6, 248e-6, 6e-6))
WHEEL_MASS = 0.32  # thesis 6
ROTOR_INERTIA = 63e-6  # about the spin axis, Cheetah-Software
GEAR = {"abad": 6.0, "hip": 6.0, "knee": 9.33}
EFFORT = {"abad": 18.0, "hip": 18.0, "knee": 27.0, "wheel": 2.1}  # N m, thesis 6
# Joint speed limits: legs from the motor (40 rad/s at 6:1, scaled for 9.33:1),
# wheel 2150 rpm (thesis 6).
VELOCITY = {"abad": 40.0, "hip": 40.0, "knee": 40.0 * 6.0 / 9.33, "wheel": 2150 * 2 * math.pi / 60}
# Position limits (rad). Chosen: abad +-0.8 covers the roll poses of Figure 4.2;
# hip/knee cover folded rest (knee 2.7) to straight-ish legs, knee kept > 0 so the
# knee always bends backwards (the IK branch the robot uses).
LIMITS = {"abad": (-0.8, 0.8), "hip": (-2.6, 1.6), "knee": (0.45, 2.8)}

LEGS = {"FR": (1, -1), "FL": (1, 1), "HR": (-1, -1), "HL": (-1, 1)}  # (front, side) signs
LEG_MASS = ABAD_MASS + HIP_MASS + SHANK_MASS + WHEEL_MASS
BODY_MASS = TOTAL_MASS - 4 * LEG_MASS


def _mirror(inertia, side):
    """Inertia of the mirror image across the xz-plane (Ixy, Iyz change sign)."""
    (ixx, ixy, ixz), (_, iyy, iyz), (_, _, izz) = inertia
    s = 1.0 if side > 0 else -1.0
    return ixx, s * ixy, ixz, iyy, s * iyz, izz


def _inertial(mass, com, ixx, ixy, ixz, iyy, iyz, izz):
    return (
        f'    <inertial>\n      <origin xyz="{com[0]:.6g} {com[1]:.6g} {com[2]:.6g}"/>\n'
        f'      <mass value="{mass:.6g}"/>\n'
        f'      <inertia ixx="{ixx:.6g}" ixy="{ixy:.6g}" ixz="{ixz:.6g}" '
        f'iyy="{iyy:.6g}" iyz="{iyz:.6g}" izz="{izz:.6g}"/>\n    </inertial>\n'
    )


def _joint(name, kind, parent, child, xyz, axis, limits=None, effort=0.0, velocity=0.0):
    lim = ""
    if kind == "revolute":
        lim = f'    <limit lower="{limits[0]}" upper="{limits[1]}" effort="{effort}" velocity="{velocity:.6g}"/>\n'
    else:
        lim = f'    <limit effort="{effort}" velocity="{velocity:.6g}"/>\n'
    return (
        f'  <joint name="{name}" type="{kind}">\n    <parent link="{parent}"/>\n'
        f'    <child link="{child}"/>\n    <origin xyz="{xyz[0]:.6g} {xyz[1]:.6g} {xyz[2]:.6g}"/>\n'
        f'    <axis xyz="{axis[0]} {axis[1]} {axis[2]}"/>\n{lim}'
        '    <dynamics damping="0.01" friction="0.0"/>\n  </joint>\n'
    )


def _transmission(joint, gear, rotor_inertia):
    return (
        f'  <transmission name="{joint}_transmission">\n'
        "    <type>transmission_interface/SimpleTransmission</type>\n"
        f'    <joint name="{joint}"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>\n'
        f'    <actuator name="{joint}_motor">\n'
        f'      <drake:rotor_inertia value="{rotor_inertia:.6g}"/>\n'
        f'      <drake:gear_ratio value="{gear:.6g}"/>\n'
        "    </actuator>\n  </transmission>\n"
    )


def _leg(leg, front, side, tire):
    out = []
    ax, ay, _ = ABAD_LOCATION
    out.append(_joint(f"{leg}_abad", "revolute", "body", f"{leg}_abad_link", (front * ax, side * ay, 0.0),
                      (1, 0, 0), LIMITS["abad"], EFFORT["abad"], VELOCITY["abad"]))
    out.append(f'  <link name="{leg}_abad_link">\n'
               + _inertial(ABAD_MASS, (ABAD_COM[0], side * ABAD_COM[1], ABAD_COM[2]), *_mirror(ABAD_I, side))
               + '    <visual><origin xyz="0 %g 0" rpy="0 1.5708 0"/><geometry><cylinder radius="0.045" length="0.06"/>'
               "</geometry></visual>\n  </link>\n" % (side * 0.03))
    out.append(_joint(f"{leg}_hip", "revolute", f"{leg}_abad_link", f"{leg}_hip_link", (0.0, side * ABAD_LINK, 0.0),
                      (0, -1, 0), LIMITS["hip"], EFFORT["hip"], VELOCITY["hip"]))
    out.append(f'  <link name="{leg}_hip_link">\n'
               + _inertial(HIP_MASS, (HIP_COM[0], side * HIP_COM[1], HIP_COM[2]), *_mirror(HIP_I, side))
               + f'    <visual><origin xyz="0 0 {-HIP_LINK / 2:.6g}"/><geometry><box size="0.03 0.025 {HIP_LINK:.6g}"/>'
               "</geometry></visual>\n  </link>\n")
    out.append(_joint(f"{leg}_knee", "revolute", f"{leg}_hip_link", f"{leg}_knee_link", (0.0, 0.0, -HIP_LINK),
                      (0, -1, 0), LIMITS["knee"], EFFORT["knee"], VELOCITY["knee"]))
    si = SHANK_I_DIAG
    out.append(f'  <link name="{leg}_knee_link">\n'
               + _inertial(SHANK_MASS, SHANK_COM, si[0], 0, 0, si[1], 0, si[2])
               + f'    <visual><origin xyz="0 0 {-SHANK_LINK / 2:.6g}"/>'
               f'<geometry><box size="0.02 0.016 {SHANK_LINK:.6g}"/>'
               "</geometry></visual>\n  </link>\n")
    out.append(_joint(f"{leg}_wheel", "continuous", f"{leg}_knee_link", f"{leg}_wheel_link",
                      (0.0, side * KNEE_Y_OFFSET, -SHANK_LINK), (0, -1, 0), None, EFFORT["wheel"], VELOCITY["wheel"]))
    # Solid disc of radius A_END and width 2 B_END, symmetric about the spin (y) axis.
    i_spin = 0.5 * WHEEL_MASS * A_END**2
    i_tr = WHEEL_MASS * (3 * A_END**2 + (2 * B_END) ** 2) / 12
    out.append(f'  <link name="{leg}_wheel_link">\n'
               + _inertial(WHEEL_MASS, (0, 0, 0), i_tr, 0, 0, i_spin, 0, i_tr)
               + '    <visual><geometry><mesh filename="wheel.obj"/></geometry></visual>\n'
               + tire_collision(leg, tire) + "  </link>\n")
    for j in ("abad", "hip", "knee"):
        out.append(_transmission(f"{leg}_{j}", GEAR[j], ROTOR_INERTIA))
    out.append(_transmission(f"{leg}_wheel", 1.0, 0.0))
    return "".join(out)


def urdf(tire: str = "hull") -> str:
    """The URDF, its tires' collision geometry `tire` (one of TIRE_COLLISIONS)."""
    bx, by, bz = BODY_BOX
    scale = BODY_MASS / 3.3  # same box, heavier (battery, computer): scale the inertia
    ixx, iyy, izz = (v * scale for v in BODY_INERTIA_3P3KG)
    head = (
        '<?xml version="1.0"?>\n<!-- Generated by generate.py: edit the figures there, not here. -->\n'
        '<robot name="wheeled_mini_cheetah" xmlns:drake="http://drake.mit.edu">\n'
        '  <link name="body">\n'
        + _inertial(BODY_MASS, (0, 0, 0), ixx, 0, 0, iyy, 0, izz)
        + f'    <visual><geometry><box size="{bx} {by} {bz}"/></geometry></visual>\n'
        f'    <collision name="body_box"><geometry><box size="{bx} {by} {bz}"/></geometry></collision>\n'
        "  </link>\n"
    )
    return head + "".join(_leg(leg, f, s, tire) for leg, (f, s) in LEGS.items()) + "</robot>\n"


def torus_spheroid_error(c: float, tilt: float) -> float:
    """Distance between the lowest points over flat ground of the torus of Figure 4.3 and of the
    spheroid (semi-axes a_end, c, a_end; axis y) with the wheel tilted by `tilt` (m).

    In the wheel frame, with d the downward unit vector, the torus's lowest point is
    -(a_end - b_end) e_z + b_end d (its centre circle's lowest point plus the tube radius) and the
    spheroid's is D^2 d / |D d|, D = diag(a_end, c, a_end) (its support point)."""
    r = A_END - B_END
    dz, dy = -math.cos(tilt), math.sin(tilt)
    h = math.hypot(A_END * dz, c * dy)
    ez = A_END**2 * dz / h - (-r + B_END * dz)
    ey = c**2 * dy / h - B_END * dy
    return math.hypot(ez, ey)


@cache
def tire_spheroid_axis() -> float:
    """Half width c of the collision spheroid along the spin axis: the c in [b_end, a_end] that
    minimises the largest `torus_spheroid_error` over the abad range LIMITS["abad"] (golden section;
    the largest error is unimodal in c)."""
    top = max(abs(v) for v in LIMITS["abad"])
    tilts = [top * k / (TIRE_FIT_SAMPLES - 1) for k in range(TIRE_FIT_SAMPLES)]

    def worst(c: float) -> float:
        return max(torus_spheroid_error(c, t) for t in tilts)

    lo, hi = B_END, A_END
    g = (math.sqrt(5) - 1) / 2
    for _ in range(60):
        m1, m2 = hi - g * (hi - lo), lo + g * (hi - lo)
        if worst(m1) < worst(m2):
            hi = m2
        else:
            lo = m1
    return 0.5 * (lo + hi)


def tire_collision(leg: str, tire: str) -> str:
    """The tire's collision geometry at the wheel frame: the torus mesh as a convex hull, or the
    spheroid of `tire_spheroid_axis`."""
    if tire == "hull":
        return (f'    <collision name="{leg}_tire"><geometry><mesh filename="wheel.obj"><drake:declare_convex/></mesh>'
                "</geometry></collision>\n")
    if tire != "spheroid":
        raise ValueError(f"tire collision {tire!r}: one of {TIRE_COLLISIONS}")
    return (f'    <collision name="{leg}_tire"><geometry><drake:ellipsoid a="{A_END:.7f}" '
            f'b="{tire_spheroid_axis():.7f}" c="{A_END:.7f}"/></geometry></collision>\n')


def wheel_obj(n_around: int = 96, n_tube: int = 32) -> str:
    """Torus of Figure 4.3: centre circle radius a_end - b_end in the xz-plane, tube radius b_end
    (the tire's visual; in the "hull" URDF also its collision geometry, as a convex hull)."""
    r = A_END - B_END
    lines = ["# torus tire, generated by generate.py"]
    for i in range(n_around):
        u = 2 * math.pi * i / n_around
        for j in range(n_tube):
            v = 2 * math.pi * j / n_tube
            rho = r + B_END * math.cos(v)
            lines.append(f"v {rho * math.cos(u):.7f} {B_END * math.sin(v):.7f} {rho * math.sin(u):.7f}")
    for i in range(n_around):
        for j in range(n_tube):
            a = i * n_tube + j + 1
            b = ((i + 1) % n_around) * n_tube + j + 1
            c = ((i + 1) % n_around) * n_tube + (j + 1) % n_tube + 1
            d = i * n_tube + (j + 1) % n_tube + 1
            lines.append(f"f {a} {b} {c}")
            lines.append(f"f {a} {c} {d}")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    for tire, name in TIRE_URDFS.items():
        (HERE / name).write_text(urdf(tire))
    (HERE / "wheel.obj").write_text(wheel_obj())
    print(f"body mass {BODY_MASS:.4f} kg, leg mass {LEG_MASS:.4f} kg, total {BODY_MASS + 4 * LEG_MASS:.4f} kg")
