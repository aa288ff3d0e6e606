"""TurtleBot3 URDF built from primitives, from the same `UnicycleModel` the planner plans with.

The planner's footprint is the outline of the robot; the body box and the wheels generated here
lie inside it, so any contact the simulator reports is also a collision for the planner (never the
other way round). Link and joint names follow the ROBOTIS URDFs (turtlebot3_description):
base_footprint → base_link, wheel_left/right_joint, caster_back_link (burger) or
caster_back_left/right_link (waffle_pi).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import shapely

from bomp_core.model.vehicles import UnicycleModel

# base_link sits this high above the ground in the ROBOTIS URDFs (base_joint z = 0.010).
BASE_LINK_HEIGHT_M = 0.010
# Clearances that keep the generated solids strictly inside the footprint and clear of the wheels.
FOOTPRINT_INSET_M = 0.002
WHEEL_GAP_M = 0.001
# The wheel guards stay clear of the floor so that only the wheels and the caster touch it.
GUARD_FLOOR_CLEARANCE_M = 0.005


@dataclass(frozen=True)
class Hardware:
    """What the footprint does not say: masses, sizes and motor limits of the real robot."""

    total_mass_kg: float
    body_height_m: float
    caster_offsets_y_m: tuple[float, ...]
    max_wheel_torque_nm: float
    wheel_mass_kg: float = 0.0285
    wheel_width_m: float = 0.018
    caster_mass_kg: float = 0.005


# Masses from the ROBOTIS spec sheets (burger 1 kg, waffle_pi 1.8 kg); stall torque of the
# Dynamixel XL430-W250 (burger, 1.4 N m at 11.1 V) and XM430-W210 (waffle_pi, 3.0 N m at 12 V);
# body heights from the ROBOTIS collision boxes.
HARDWARE: dict[str, Hardware] = {
    "burger": Hardware(
        total_mass_kg=1.0, body_height_m=0.143, caster_offsets_y_m=(0.0,), max_wheel_torque_nm=1.4
    ),
    "waffle_pi": Hardware(
        total_mass_kg=1.8, body_height_m=0.094, caster_offsets_y_m=(-0.064, 0.064), max_wheel_torque_nm=3.0
    ),
}


def hardware_for(model: UnicycleModel) -> Hardware:
    try:
        return HARDWARE[model.name]
    except KeyError:
        raise ValueError(f"no TurtleBot3 hardware data for {model.name!r}; known: {', '.join(HARDWARE)}") from None


@dataclass(frozen=True)
class Box:
    """Axis-aligned box in the base_link frame: centre and full sizes, metres."""

    center_m: tuple[float, float, float]
    size_m: tuple[float, float, float]


@dataclass(frozen=True)
class RobotGeometry:
    """Every solid of the generated robot, derived from a UnicycleModel and its Hardware."""

    model: UnicycleModel
    hardware: Hardware
    body: Box
    # Collision-only boxes around the wheels (see _wheel_solid for why the wheels need them).
    wheel_guards: tuple[Box, Box]
    caster_radius_m: float
    caster_positions_m: tuple[tuple[float, float, float], ...]

    @property
    def body_mass_kg(self) -> float:
        hw = self.hardware
        return hw.total_mass_kg - 2 * hw.wheel_mass_kg - len(self.caster_positions_m) * hw.caster_mass_kg


def robot_geometry(model: UnicycleModel, hardware: Hardware | None = None) -> RobotGeometry:
    hw = hardware or hardware_for(model)
    footprint = shapely.Polygon(model.footprint)
    # The wheels have their real size and must fit the footprint as they are; the body box is
    # ours to choose, so it keeps a small inset.
    _check_wheels_inside(model, hw, footprint)
    outline = footprint.buffer(-FOOTPRINT_INSET_M, join_style="mitre")
    half_width = model.wheel_separation_m / 2 - hw.wheel_width_m / 2 - WHEEL_GAP_M
    x_min, x_max = _box_x_range(outline, half_width)
    body = Box(
        center_m=((x_min + x_max) / 2, 0.0, hw.body_height_m / 2),
        size_m=(x_max - x_min, 2 * half_width, hw.body_height_m),
    )
    # A ball caster touching the ground, 20 mm in from the rear of the body, as on the real robots.
    radius = BASE_LINK_HEIGHT_M / 2
    casters = tuple((x_min + 0.020, y, -radius) for y in hw.caster_offsets_y_m)
    return RobotGeometry(model, hw, body, _wheel_guards(model, hw), radius, casters)


def _wheel_guards(model: UnicycleModel, hw: Hardware) -> tuple[Box, Box]:
    """The wheels' outline (2r long, tyre wide) from 5 mm above the floor to the wheel top."""
    r = model.wheel_radius_m
    bottom, top = GUARD_FLOOR_CLEARANCE_M - BASE_LINK_HEIGHT_M, 2 * r - BASE_LINK_HEIGHT_M
    size = (2 * r, hw.wheel_width_m, top - bottom)
    y = model.wheel_separation_m / 2
    return Box((0.0, y, (top + bottom) / 2), size), Box((0.0, -y, (top + bottom) / 2), size)


def _check_wheels_inside(model: UnicycleModel, hw: Hardware, outline: shapely.Polygon) -> None:
    r, half_sep, half_w = model.wheel_radius_m, model.wheel_separation_m / 2, hw.wheel_width_m / 2
    for side in (1, -1):
        y0, y1 = sorted((side * (half_sep - half_w), side * (half_sep + half_w)))
        if not outline.contains(shapely.box(-r, y0, r, y1)):
            raise ValueError(f"{model.name}: the footprint does not contain the wheels")


def _box_x_range(outline: shapely.Polygon, half_width: float) -> tuple[float, float]:
    """Longest x-interval [a, b] with the box [a, b] x [-h, h] inside the convex outline.

    For a convex outline the box is inside exactly when its four corners are, so it is the
    intersection of the outline's chords at y = -h and y = +h.
    """
    big = 1e3
    lows, highs = [], []
    for y in (-half_width, half_width):
        chord = outline.intersection(shapely.LineString([(-big, y), (big, y)]))
        if chord.is_empty:
            raise ValueError("the footprint is too narrow for a body between the wheels")
        x0, _, x1, _ = chord.bounds
        lows.append(x0)
        highs.append(x1)
    if max(lows) >= min(highs):
        raise ValueError("the footprint leaves no room for a body box")
    return max(lows), min(highs)


def urdf_text(geometry: RobotGeometry) -> str:
    g, hw, r = geometry, geometry.hardware, geometry.model.wheel_radius_m
    parts = [
        f'<?xml version="1.0"?>\n<robot name="turtlebot3_{g.model.name}">',
        # pybullet makes a massless root link static, so base_footprint gets a token mass.
        _link("base_footprint", _inertial(0.001, (0, 0, 0), (1e-7, 1e-7, 1e-7))),
        _fixed_joint("base_joint", "base_footprint", "base_link", (0, 0, BASE_LINK_HEIGHT_M)),
        _link("base_link", _box_solid(g.body) + _guards(g) + _body_inertial(g)),
    ]
    for side, y in (("left", g.model.wheel_separation_m / 2), ("right", -g.model.wheel_separation_m / 2)):
        parts.append(_link(f"wheel_{side}_link", _wheel_solid(r, hw)))
        parts.append(_wheel_joint(f"wheel_{side}_joint", f"wheel_{side}_link", (0, y, r - BASE_LINK_HEIGHT_M)))
    for name, position in zip(_caster_names(len(g.caster_positions_m)), g.caster_positions_m):
        parts.append(_link(f"{name}_link", _caster_solid(g.caster_radius_m, hw.caster_mass_kg)))
        parts.append(_fixed_joint(f"{name}_joint", "base_link", f"{name}_link", position))
    parts.append("</robot>\n")
    return "\n".join(parts)


def _caster_names(count: int) -> tuple[str, ...]:
    return ("caster_back",) if count == 1 else tuple(f"caster_back_{s}" for s in ("right", "left")[:count])


def _xyz(v: tuple[float, ...]) -> str:
    return " ".join(f"{c:.6g}" for c in v)


def _link(name: str, body: str) -> str:
    return f'  <link name="{name}">\n{body}  </link>'


def _inertial(mass_kg: float, origin: tuple[float, ...], diag: tuple[float, float, float]) -> str:
    ixx, iyy, izz = diag
    return (
        f'    <inertial><origin xyz="{_xyz(origin)}"/><mass value="{mass_kg:.6g}"/>'
        f'<inertia ixx="{ixx:.6g}" ixy="0" ixz="0" iyy="{iyy:.6g}" iyz="0" izz="{izz:.6g}"/></inertial>\n'
    )


def _solid(origin: tuple[float, ...], geometry: str) -> str:
    inner = f'<origin xyz="{_xyz(origin)}"/><geometry>{geometry}</geometry>'
    return f"    <visual>{inner}</visual>\n    <collision>{inner}</collision>\n"


def _box_solid(box: Box) -> str:
    return _solid(box.center_m, f'<box size="{_xyz(box.size_m)}"/>')


def _guards(g: RobotGeometry) -> str:
    return "".join(
        f'    <collision><origin xyz="{_xyz(b.center_m)}"/>'
        f'<geometry><box size="{_xyz(b.size_m)}"/></geometry></collision>\n'
        for b in g.wheel_guards
    )


def _body_inertial(g: RobotGeometry) -> str:
    """A solid box's inertia: the battery and boards fill the real robot's body fairly evenly."""
    a, b, c = g.body.size_m
    m = g.body_mass_kg / 12
    return _inertial(g.body_mass_kg, g.body.center_m, (m * (b * b + c * c), m * (a * a + c * c), m * (a * a + b * b)))


def _wheel_solid(radius_m: float, hw: Hardware) -> str:
    """A cylinder to look at, a sphere of the same radius to roll on.

    Bullet's cylinder touches a plane at one rim edge, which moves the centre of rotation by up
    to half the tyre width and bends straight lines; a sphere touches exactly below the axle,
    where a real tyre's contact patch is centred. The sphere is wider than the tyre, so the
    simulator lets the wheels touch only the floor, and the base's wheel guards (boxes of the
    tyre's real outline) take the wheels' part in obstacle contacts.
    The joint frame is turned so that the link's z axis (the cylinder axis) is the axle.
    """
    m, h = hw.wheel_mass_kg, hw.wheel_width_m
    side = m * (3 * radius_m**2 + h**2) / 12
    visual = f'    <visual><geometry><cylinder radius="{radius_m:.6g}" length="{h:.6g}"/></geometry></visual>\n'
    collision = f'    <collision><geometry><sphere radius="{radius_m:.6g}"/></geometry></collision>\n'
    return visual + collision + _inertial(m, (0, 0, 0), (side, side, m * radius_m**2 / 2))


def _caster_solid(radius_m: float, mass_kg: float) -> str:
    inertia = 2 * mass_kg * radius_m**2 / 5
    return _solid((0, 0, 0), f'<sphere radius="{radius_m:.6g}"/>') + _inertial(mass_kg, (0, 0, 0), (inertia,) * 3)


def _fixed_joint(name: str, parent: str, child: str, xyz: tuple[float, ...]) -> str:
    return (
        f'  <joint name="{name}" type="fixed"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="{_xyz(xyz)}"/></joint>'
    )


def _wheel_joint(name: str, child: str, xyz: tuple[float, ...]) -> str:
    # As in ROBOTIS: rpy -pi/2 about x puts the joint's z axis along base +y, so a positive wheel
    # velocity drives the robot forward on both sides.
    return (
        f'  <joint name="{name}" type="continuous"><parent link="base_link"/><child link="{child}"/>'
        f'<origin xyz="{_xyz(xyz)}" rpy="{-math.pi / 2:.9f} 0 0"/><axis xyz="0 0 1"/></joint>'
    )


def write_urdf(geometry: RobotGeometry, directory: str | Path) -> Path:
    """Write the URDF into `directory` (pybullet loads robots from files only)."""
    path = Path(directory) / f"turtlebot3_{geometry.model.name}.urdf"
    path.write_text(urdf_text(geometry))
    return path
