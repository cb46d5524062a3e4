"""Domain specs: everything that differs between two robots of the bin-arm sim.

A domain is one :class:`DomainSpec`. Domains share the action semantics (Cartesian deltas of the
grasp point, yaw, gripper) and the workspace; they differ the way RoboNet's robots differ: arm look
and link lengths, camera pose, lighting, table/bin colours, the object set and its physics.
Adding a domain C is one more entry in :data:`DOMAINS`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

RGBA = tuple[float, float, float, float]


@dataclass(frozen=True)
class CameraSpec:
    """The `top` camera, aimed at the bin centre from spherical coordinates around it."""

    azimuth_deg: float  # 0 = on the +x side (facing the robot), counter-clockwise seen from above
    elevation_deg: float  # above the table plane
    distance: float  # metres from the look-at point
    fovy_deg: float
    lookat: tuple[float, float, float] = (0.0, 0.0, 0.02)

    def position(self) -> tuple[float, float, float]:
        az, el = math.radians(self.azimuth_deg), math.radians(self.elevation_deg)
        cx, cy, cz = self.lookat
        return (
            cx + self.distance * math.cos(el) * math.cos(az),
            cy + self.distance * math.cos(el) * math.sin(az),
            cz + self.distance * math.sin(el),
        )

    def view_direction(self) -> tuple[float, float, float]:
        """Unit vector the camera looks along (from its position to the look-at point)."""
        p = self.position()
        d = [c - q for c, q in zip(self.lookat, p, strict=True)]
        n = math.sqrt(sum(v * v for v in d))
        return (d[0] / n, d[1] / n, d[2] / n)


@dataclass(frozen=True)
class ArmSpec:
    """A 5-joint arm (base yaw, shoulder/elbow/wrist pitch, wrist yaw) ending in a parallel gripper.

    The gripper is welded to a mocap target; the joints follow through the physics.
    """

    base_pos: tuple[float, float]  # (x, y) of the base yaw axis on the table plane
    shoulder_height: float  # height of the shoulder pitch axis above the table
    upper_arm: float  # shoulder -> elbow length
    forearm: float  # elbow -> wrist length
    wrist_drop: float  # wrist pitch axis -> grasp point (vertical, the gripper points down)
    link_radius: float
    link_rgba: RGBA
    joint_rgba: RGBA
    gripper_rgba: RGBA
    pad_rgba: RGBA
    style: str  # "pedestal" (one arm on a post) or "torso" (torso, head, a passive second arm)
    body_rgba: RGBA  # pedestal or torso colour


@dataclass(frozen=True)
class ObjectSetSpec:
    """How objects are sampled for each episode."""

    shapes: tuple[str, ...]  # MuJoCo primitive types: box, cylinder, sphere, capsule, ellipsoid
    palette: tuple[RGBA, ...]
    half_size: tuple[float, float]  # range of half-extents (m)
    mass: tuple[float, float]  # kg
    friction: tuple[float, float]  # sliding friction coefficient
    count: tuple[int, int] = (3, 6)  # inclusive


@dataclass(frozen=True)
class LightSpec:
    direction: tuple[float, float, float]
    diffuse: tuple[float, float, float]
    ambient: tuple[float, float, float]
    headlight: tuple[float, float, float]  # the camera-attached light's diffuse colour


@dataclass(frozen=True)
class DomainSpec:
    name: str
    robot_type: str  # LeRobot dataset ``robot_type``
    description: str
    arm: ArmSpec
    camera: CameraSpec
    light: LightSpec
    table_rgba: RGBA
    bin_rgba: RGBA
    floor_rgba: RGBA
    objects: ObjectSetSpec
    task: str = "explore the bin: push and grasp the objects"
    extra: dict = field(default_factory=dict)


# The workspace of the grasp point is shared by every domain (sim/spec.py).


DOMAINS: dict[str, DomainSpec] = {
    "A": DomainSpec(
        name="A",
        robot_type="advcurio_sawyer_sim",
        description="Sawyer-like: one red arm on a black pedestal, warm light, wooden table, grey bin",
        arm=ArmSpec(
            base_pos=(-0.52, 0.0),
            shoulder_height=0.34,
            upper_arm=0.40,
            forearm=0.36,
            wrist_drop=0.17,
            link_radius=0.035,
            link_rgba=(0.72, 0.08, 0.08, 1.0),
            joint_rgba=(0.15, 0.15, 0.15, 1.0),
            gripper_rgba=(0.2, 0.2, 0.22, 1.0),
            pad_rgba=(0.05, 0.05, 0.05, 1.0),
            style="pedestal",
            body_rgba=(0.08, 0.08, 0.08, 1.0),
        ),
        camera=CameraSpec(azimuth_deg=0.0, elevation_deg=58.0, distance=0.68, fovy_deg=48.0),
        light=LightSpec(
            direction=(0.3, 0.2, -1.0),
            diffuse=(0.85, 0.8, 0.7),
            ambient=(0.35, 0.33, 0.3),
            headlight=(0.25, 0.25, 0.25),
        ),
        table_rgba=(0.55, 0.38, 0.22, 1.0),
        bin_rgba=(0.45, 0.47, 0.5, 1.0),
        floor_rgba=(0.3, 0.3, 0.32, 1.0),
        objects=ObjectSetSpec(
            shapes=("box", "cylinder"),
            palette=(
                (0.9, 0.1, 0.1, 1.0),
                (0.1, 0.7, 0.1, 1.0),
                (0.1, 0.2, 0.9, 1.0),
                (0.95, 0.85, 0.1, 1.0),
                (0.95, 0.5, 0.05, 1.0),
                (0.6, 0.1, 0.7, 1.0),
            ),
            half_size=(0.016, 0.028),
            mass=(0.04, 0.12),
            friction=(0.8, 1.1),
        ),
        task="explore the bin with the sawyer-like arm",
    ),
    "B": DomainSpec(
        name="B",
        robot_type="advcurio_baxter_sim",
        description="Baxter-like: torso with two arms (one active), cool side light, white table, green bin",
        arm=ArmSpec(
            base_pos=(-0.50, 0.16),
            shoulder_height=0.30,
            upper_arm=0.34,
            forearm=0.42,
            wrist_drop=0.20,
            link_radius=0.042,
            link_rgba=(0.62, 0.62, 0.64, 1.0),
            joint_rgba=(0.75, 0.12, 0.12, 1.0),
            gripper_rgba=(0.1, 0.1, 0.1, 1.0),
            pad_rgba=(0.85, 0.85, 0.85, 1.0),
            style="torso",
            body_rgba=(0.2, 0.2, 0.22, 1.0),
        ),
        camera=CameraSpec(azimuth_deg=40.0, elevation_deg=50.0, distance=0.72, fovy_deg=46.0),
        light=LightSpec(
            direction=(-0.6, 0.5, -0.8),
            diffuse=(0.6, 0.68, 0.8),
            ambient=(0.22, 0.24, 0.28),
            headlight=(0.3, 0.3, 0.32),
        ),
        table_rgba=(0.86, 0.86, 0.84, 1.0),
        bin_rgba=(0.18, 0.45, 0.25, 1.0),
        floor_rgba=(0.55, 0.5, 0.45, 1.0),
        objects=ObjectSetSpec(
            shapes=("box", "sphere", "capsule", "ellipsoid"),
            palette=(
                (0.95, 0.6, 0.7, 1.0),
                (0.5, 0.8, 0.95, 1.0),
                (0.3, 0.3, 0.3, 1.0),
                (0.95, 0.95, 0.95, 1.0),
                (0.55, 0.35, 0.2, 1.0),
                (0.7, 0.9, 0.4, 1.0),
            ),
            half_size=(0.018, 0.03),
            mass=(0.08, 0.22),
            friction=(0.55, 0.85),
        ),
        task="explore the bin with the baxter-like arm",
    ),
}


def check_domain(name: str) -> None:
    """Fail early on an unknown domain, listing the valid ones; under stock LeRobot tools (whose
    draccus buries the reason in a traceback) the reason is printed first as one line."""
    try:
        get_domain(name)
    except ValueError as e:
        from lerobot_advcurio.stock_cli import refuse

        refuse(e)


def get_domain(name: str) -> DomainSpec:
    """Return the spec of domain ``name``; a clear error lists the valid names otherwise."""
    try:
        return DOMAINS[name]
    except KeyError:
        raise ValueError(f"unknown domain {name!r}: valid domains are {', '.join(sorted(DOMAINS))}") from None
