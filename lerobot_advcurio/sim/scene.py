"""MJCF of the bin-arm scene: table, bin, objects, a 5-joint arm with a parallel gripper, one camera.

The whole model is generated from a :class:`~lerobot_advcurio.sim.domains.DomainSpec` plus the
objects sampled for an episode, so nothing is downloaded and every difference between domains
lives in the spec. The gripper ("hand" body) is welded to a mocap body ("target"); the hand's
origin is the grasp point between the fingertips, so the mocap pose *is* the commanded grasp pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lerobot_advcurio.sim.domains import ArmSpec, CameraSpec, DomainSpec
from lerobot_advcurio.sim.spec import BIN_HALF, BIN_WALL_HEIGHT, WORKSPACE_HIGH

# Simulation constants shared by every domain.
TIMESTEP = 0.004
FINGER_TRAVEL = 0.045  # each finger opens this far from the centre (max aperture 9 cm)
PAD_HALF = (0.012, 0.006, 0.025)  # pad box half-extents (x, y, z)
PAD_CENTER_Z = 0.015  # pads span z in [-0.01, 0.04] around the grasp point
PALM_Z = 0.055  # palm box centre above the grasp point

# Collision bits: scenery and objects are bit 1; gripper parts are bit 2 and touch only bit 1,
# so fingers never collide with each other or with the palm; arm links collide with nothing.
_SCENE = 'contype="1" conaffinity="1"'
_GRIPPER = 'contype="2" conaffinity="1"'
_VISUAL = 'contype="0" conaffinity="0"'


@dataclass(frozen=True)
class ObjectSpec:
    shape: str
    size: tuple[float, ...]  # MuJoCo size attribute for the shape
    rgba: tuple[float, float, float, float]
    mass: float
    friction: float
    pos: tuple[float, float, float]
    yaw: float

    @property
    def footprint(self) -> float:
        """Radius of the object's footprint on the bin floor."""
        if self.shape in ("box", "ellipsoid"):
            return math.hypot(self.size[0], self.size[1])
        if self.shape == "capsule":  # lies on its side: cylinder half-length + cap
            return self.size[0] + self.size[1]
        return self.size[0]


def _rest_height(shape: str, size: tuple[float, ...]) -> float:
    if shape in ("box", "ellipsoid"):
        return size[2]
    if shape == "cylinder":
        return size[1]
    return size[0]  # sphere, capsule lying on its side


def sample_objects(domain: DomainSpec, rng: np.random.Generator) -> list[ObjectSpec]:
    """Sample this episode's objects: count, shapes, sizes, colours, mass, friction, placement."""
    spec = domain.objects
    n = int(rng.integers(spec.count[0], spec.count[1] + 1))
    lo, hi = spec.half_size
    objects: list[ObjectSpec] = []
    for _ in range(n):
        shape = str(rng.choice(spec.shapes))
        if shape in ("box", "ellipsoid"):
            size = tuple(float(v) for v in rng.uniform(lo, hi, size=3))
        elif shape == "cylinder":
            size = (float(rng.uniform(lo, hi)), float(rng.uniform(lo, hi)))
        elif shape == "capsule":
            size = (float(rng.uniform(lo, hi) * 0.75), float(rng.uniform(lo, hi)))
        else:
            size = (float(rng.uniform(lo, hi)),)
        rgba = tuple(float(c) for c in spec.palette[int(rng.integers(len(spec.palette)))])
        candidate = ObjectSpec(shape, size, rgba, 0.0, 0.0, (0.0, 0.0, 0.0), 0.0)
        margin = min(BIN_HALF - candidate.footprint - 0.01, WORKSPACE_HIGH[0])
        for _attempt in range(50):
            xy = rng.uniform(-margin, margin, size=2)
            if all(math.dist(xy, o.pos[:2]) > candidate.footprint + o.footprint + 0.005 for o in objects):
                break
        objects.append(
            ObjectSpec(
                shape=shape,
                size=size,
                rgba=rgba,  # type: ignore[arg-type]
                mass=float(rng.uniform(*spec.mass)),
                friction=float(rng.uniform(*spec.friction)),
                pos=(float(xy[0]), float(xy[1]), _rest_height(shape, size) + 0.002),
                yaw=float(rng.uniform(-math.pi, math.pi)),
            )
        )
    return objects


def _fmt(values) -> str:
    return " ".join(f"{float(v):.6g}" for v in values)


def camera_xyaxes(cam: CameraSpec) -> tuple[float, ...]:
    """MJCF ``xyaxes`` for a camera at ``cam.position()`` looking at ``cam.lookat`` with z up."""
    forward = np.asarray(cam.view_direction())
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    return (*right, *up)


def _object_xml(i: int, obj: ObjectSpec) -> str:
    euler = f"0 0 {obj.yaw:.6g}" if obj.shape != "capsule" else f"{math.pi / 2:.6g} 0 {obj.yaw:.6g}"
    return (
        f'<body name="obj{i}" pos="{_fmt(obj.pos)}">'
        f'<freejoint name="obj{i}_joint"/>'
        f'<geom name="obj{i}" type="{obj.shape}" size="{_fmt(obj.size)}" euler="{euler}" '
        f'rgba="{_fmt(obj.rgba)}" mass="{obj.mass:.6g}" friction="{obj.friction:.6g} 0.01 0.0002" '
        f'condim="4" {_SCENE}/></body>'
    )


def _arm_xml(arm: ArmSpec) -> str:
    r = arm.link_radius
    bx, by = arm.base_pos
    sh = arm.shoulder_height
    if arm.style == "pedestal":
        base_geoms = (
            f'<geom type="cylinder" size="{r * 1.5:.4g} {(sh + 0.75) / 2:.4g}" '
            f'pos="0 0 {(sh - 0.75) / 2:.4g}" rgba="{_fmt(arm.body_rgba)}" {_VISUAL}/>'
            f'<geom type="cylinder" size="{r * 1.8:.4g} 0.02" pos="0 0 {sh - 0.05:.4g}" '
            f'rgba="{_fmt(arm.joint_rgba)}" {_VISUAL}/>'
        )
    else:  # torso mount: a short shoulder stub (the torso itself is static scenery)
        base_geoms = (
            f'<geom type="cylinder" size="{r * 1.3:.4g} 0.06" pos="0 0 {sh:.4g}" '
            f'rgba="{_fmt(arm.joint_rgba)}" {_VISUAL}/>'
        )
    link = f'rgba="{_fmt(arm.link_rgba)}" {_VISUAL}'
    joint_look = f'rgba="{_fmt(arm.joint_rgba)}" {_VISUAL}'
    hinge = 'damping="4" armature="0.02"'
    wrist_len = arm.wrist_drop - (PALM_Z + 0.012)
    pad_y = PAD_HALF[1]
    pads = ""
    for side, sign in (("l", 1.0), ("r", -1.0)):
        pads += (
            f'<body name="finger_{side}" gravcomp="1">'
            f'<joint name="finger_{side}" type="slide" axis="0 {sign:g} 0" range="0 {FINGER_TRAVEL}" '
            f'limited="true" solreflimit="0.008 1" damping="8" armature="0.01"/>'
            f'<geom name="pad_{side}" type="box" size="{_fmt(PAD_HALF)}" '
            f'pos="0 {sign * pad_y:.4g} {PAD_CENTER_Z}" rgba="{_fmt(arm.pad_rgba)}" '
            f'friction="1.6 0.02 0.0005" condim="4" mass="0.03" {_GRIPPER}/>'
            f"</body>"
        )
    return f"""
    <body name="arm_base" pos="{bx:.4g} {by:.4g} 0" gravcomp="1">
      <joint name="base_yaw" type="hinge" axis="0 0 1" {hinge}/>
      {base_geoms}
      <body name="shoulder" pos="0 0 {sh:.4g}" gravcomp="1">
        <joint name="shoulder_pitch" type="hinge" axis="0 1 0" {hinge}/>
        <geom type="sphere" size="{r * 1.35:.4g}" {joint_look} mass="0.5"/>
        <geom type="capsule" fromto="0 0 0 {arm.upper_arm:.4g} 0 0" size="{r:.4g}" {link} mass="1.0"/>
        <body name="elbow" pos="{arm.upper_arm:.4g} 0 0" gravcomp="1">
          <joint name="elbow_pitch" type="hinge" axis="0 1 0" {hinge}/>
          <geom type="sphere" size="{r * 1.15:.4g}" {joint_look} mass="0.3"/>
          <geom type="capsule" fromto="0 0 0 {arm.forearm:.4g} 0 0" size="{r * 0.85:.4g}" {link} mass="0.8"/>
          <body name="wrist" pos="{arm.forearm:.4g} 0 0" gravcomp="1">
            <joint name="wrist_pitch" type="hinge" axis="0 1 0" {hinge}/>
            <geom type="sphere" size="{r:.4g}" {joint_look} mass="0.2"/>
            <geom type="capsule" fromto="0 0 0 0 0 {-wrist_len:.4g}" size="{r * 0.6:.4g}" {link} mass="0.3"/>
            <body name="hand" pos="0 0 {-arm.wrist_drop:.4g}" gravcomp="1">
              <joint name="wrist_yaw" type="hinge" axis="0 0 1" {hinge}/>
              <site name="grasp" pos="0 0 0" size="0.004" rgba="1 1 1 0"/>
              <geom name="palm" type="box" size="0.06 0.018 0.012" pos="0 0 {PALM_Z}"
                    rgba="{_fmt(arm.gripper_rgba)}" mass="0.3" {_GRIPPER}/>
              {pads}
            </body>
          </body>
        </body>
      </body>
    </body>"""


def _scenery_xml(domain: DomainSpec) -> str:
    arm = domain.arm
    t = 0.01  # wall half-thickness
    wall_h = BIN_WALL_HEIGHT / 2
    bin_rgba = _fmt(domain.bin_rgba)
    walls = ""
    for name, pos, size in (
        ("wall_px", (BIN_HALF + t, 0, wall_h), (t, BIN_HALF + 2 * t, wall_h)),
        ("wall_nx", (-BIN_HALF - t, 0, wall_h), (t, BIN_HALF + 2 * t, wall_h)),
        ("wall_py", (0, BIN_HALF + t, wall_h), (BIN_HALF, t, wall_h)),
        ("wall_ny", (0, -BIN_HALF - t, wall_h), (BIN_HALF, t, wall_h)),
    ):
        walls += f'<geom name="{name}" type="box" pos="{_fmt(pos)}" size="{_fmt(size)}" rgba="{bin_rgba}" {_SCENE}/>'
    extra = ""
    if arm.style == "torso":
        bx, by = arm.base_pos
        tx = bx - 0.12
        body = _fmt(arm.body_rgba)
        link = _fmt(arm.link_rgba)
        joint = _fmt(arm.joint_rgba)
        sh = arm.shoulder_height
        # Torso, head with its screen, and the passive (second) arm folded beside the table.
        extra = (
            f'<geom type="box" pos="{tx:.4g} 0 {(sh - 0.75) / 2 + 0.05:.4g}" size="0.1 0.22 {(sh + 0.85) / 2:.4g}" rgba="{body}" {_VISUAL}/>'
            f'<geom type="box" pos="{tx + 0.02:.4g} 0 {sh + 0.2:.4g}" size="0.03 0.11 0.08" rgba="{joint}" {_VISUAL}/>'
            f'<geom type="box" pos="{tx + 0.052:.4g} 0 {sh + 0.2:.4g}" size="0.002 0.09 0.06" rgba="0.9 0.75 0.2 1" {_VISUAL}/>'
            f'<geom type="capsule" fromto="{bx:.4g} {-by:.4g} {sh:.4g} {bx + 0.16:.4g} {-by - 0.2:.4g} {sh - 0.05:.4g}" size="{arm.link_radius:.4g}" rgba="{link}" {_VISUAL}/>'
            f'<geom type="capsule" fromto="{bx + 0.16:.4g} {-by - 0.2:.4g} {sh - 0.05:.4g} {bx + 0.3:.4g} {-by - 0.26:.4g} 0.08" size="{arm.link_radius * 0.85:.4g}" rgba="{link}" {_VISUAL}/>'
            f'<geom type="sphere" pos="{bx:.4g} {-by:.4g} {sh:.4g}" size="{arm.link_radius * 1.35:.4g}" rgba="{joint}" {_VISUAL}/>'
        )
    return f"""
    <geom name="floor" type="plane" pos="0 0 -0.75" size="3 3 0.1" rgba="{_fmt(domain.floor_rgba)}" {_SCENE}/>
    <geom name="table" type="box" pos="0 0 -0.03" size="0.4 0.55 0.02" rgba="{_fmt(domain.table_rgba)}" {_SCENE}/>
    <geom name="bin_floor" type="box" pos="0 0 -0.005" size="{BIN_HALF + 2 * t:.4g} {BIN_HALF + 2 * t:.4g} 0.005" rgba="{bin_rgba}" {_SCENE}/>
    {walls}
    {extra}"""


def build_mjcf(
    domain: DomainSpec,
    objects: list[ObjectSpec],
    image_size: tuple[int, int],
) -> str:
    """Return the MJCF XML of ``domain`` with ``objects`` in the bin, rendered at ``image_size``."""
    height, width = image_size
    cam = domain.camera
    light = domain.light
    objs = "\n    ".join(_object_xml(i, o) for i, o in enumerate(objects))
    return f"""<mujoco model="binarm_{domain.name}">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{TIMESTEP}" integrator="implicitfast" cone="elliptic" impratio="10"/>
  <visual>
    <quality shadowsize="0" offsamples="0"/>
    <global offwidth="{max(width, 64)}" offheight="{max(height, 48)}" fovy="{cam.fovy_deg}"/>
    <headlight ambient="{_fmt(light.ambient)}" diffuse="{_fmt(light.headlight)}" specular="0 0 0"/>
    <map znear="0.01" zfar="10"/>
  </visual>
  <worldbody>
    <light name="key" directional="true" dir="{_fmt(light.direction)}" diffuse="{_fmt(light.diffuse)}"
           specular="0.1 0.1 0.1" castshadow="false"/>
    <camera name="top" pos="{_fmt(cam.position())}" xyaxes="{_fmt(camera_xyaxes(cam))}" fovy="{cam.fovy_deg}"/>
    {_scenery_xml(domain)}
    {_arm_xml(domain.arm)}
    <body name="target" mocap="true" pos="0 0 0.15">
      <geom type="sphere" size="0.005" rgba="0 0 0 0" {_VISUAL} group="5"/>
    </body>
    {objs}
  </worldbody>
  <equality>
    <weld name="grasp_weld" body1="target" body2="hand" relpose="0 0 0 1 0 0 0" solref="0.01 1"/>
  </equality>
  <actuator>
    <position name="finger_l" joint="finger_l" kp="400" ctrlrange="0 {FINGER_TRAVEL}" forcerange="-12 12"/>
    <position name="finger_r" joint="finger_r" kp="400" ctrlrange="0 {FINGER_TRAVEL}" forcerange="-12 12"/>
  </actuator>
</mujoco>"""


def arm_ik(arm: ArmSpec, x: float, y: float, z: float, yaw: float) -> np.ndarray:
    """Joint angles [base_yaw, shoulder, elbow, wrist_pitch, wrist_yaw] that put the grasp point at
    (x, y, z) with the gripper pointing down and rotated by ``yaw`` (elbow-up solution)."""
    bx, by = arm.base_pos
    base = math.atan2(y - by, x - bx)
    reach = math.hypot(x - bx, y - by)
    height = z + arm.wrist_drop - arm.shoulder_height
    l1, l2 = arm.upper_arm, arm.forearm
    cos_elbow = (reach**2 + height**2 - l1**2 - l2**2) / (2 * l1 * l2)
    a2 = -math.acos(max(-1.0, min(1.0, cos_elbow)))  # elbow above the shoulder-wrist line
    a1 = math.atan2(height, reach) - math.atan2(l2 * math.sin(a2), l1 + l2 * math.cos(a2))
    # Hinges about +y pitch the link downwards for positive angles.
    shoulder, elbow = -a1, -a2
    wrist = -(shoulder + elbow)  # keep the wrist link vertical
    wrist_yaw = math.atan2(math.sin(yaw - base), math.cos(yaw - base))
    return np.array([base, shoulder, elbow, wrist, wrist_yaw])
