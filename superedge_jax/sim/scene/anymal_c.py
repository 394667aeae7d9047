"""The project's own ANYmal C description, written as data and rendered to MJCF.

The physical numbers (masses, inertias, joint frames, axes, ranges, actuator gains, foot
contact parameters, standing pose) are ANYmal C facts from ANYbotics' public description as
packaged for MuJoCo; the geometry used for collisions and visuals is this project's own
primitive shapes:

- feet: spheres of radius 0.03 (soft contact, friction 0.8), the only geoms meant to touch
  the ground during normal walking;
- base: five spheres of radius 0.09 along the body's long axis, covering the base box
  (half sizes 0.29 x 0.07 x 0.09 plus its end boxes), so that a fall onto the belly or side
  is a real contact with the terrain. Spheres, not a box, because MJX collides a sphere
  with a height field against a 3 x 3 cell sub-grid instead of the ~14 x 14 a box needs;
- knees: one sphere of radius 0.05 at each knee (the shank joint), so that kneeling on a
  step or falling onto a leg is a contact too.

Robot geoms collide with the terrain only (contype 1 / conaffinity 0 on the robot,
contype 0 / conaffinity 1 on the terrain), so there are no self-collision pairs.

Training the locomotion policy uses ``body_collision=False`` (feet-only contacts, cheaper
in MJX; docs/benchmarks.md has the rates): the fall rule ends an episode once a base or knee sphere comes within
its 2 cm margin of the ground, i.e. before that sphere could touch it, so up to the
termination the dynamics are the same as with body collision on.
"""

from __future__ import annotations

from typing import Dict, Sequence

LEGS = ("LF", "RF", "LH", "RH")
JOINTS = tuple(f"{leg}_{j}" for leg in LEGS for j in ("HAA", "HFE", "KFE"))

BASE = {
    "mass": 19.2035,
    "com": (0.0025, 0.0, 0.0502071),
    "inertia_quat": (0.5, 0.5, 0.5, 0.5),
    "diaginertia": (0.639559, 0.624031, 0.217374),
}
LIDAR_SITE = (-0.364, 0.0, 0.142)
LIDAR_CAGE = {"pos": (-0.364, 0.0, 0.1335), "radius": 0.07, "half_height": 0.06}

_HIP_INERTIA_A = {
    "mass": 2.781,
    "com": (0.0566606, -0.015294, -0.00829784),
    "quat": (-0.127978, 0.709783, -0.135278, 0.679359),
    "diag": (0.00585729, 0.00491868, 0.00329081),
}
_HIP_INERTIA_B = {
    "mass": 2.781,
    "com": (0.0567633, 0.015294, -0.00829784),
    "quat": (0.13524, 0.679072, 0.127985, 0.710065),
    "diag": (0.00585928, 0.0049205, 0.00329064),
}
_THIGH_INERTIA_A = {
    "mass": 3.071,
    "com": (0.0308147, 4.64995e-05, -0.245696),
    "quat": (0.993166, -0.00515309, -0.0806592, 0.0841972),
    "diag": (0.03025, 0.0298943, 0.00418465),
}
_THIGH_INERTIA_B = {
    "mass": 3.071,
    "com": (0.0308147, 4.64995e-05, -0.245696),
    "quat": (0.992775, -0.00512735, -0.0806685, 0.0886811),
    "diag": (0.0302511, 0.0298933, 0.0041845),
}
_SHANK_INERTIA_A = {
    "mass": 0.58842,
    "com": (0.005462, -0.0612528, -0.0806598),
    "quat": (0.992934, -0.115904, -0.00105487, -0.0254421),
    "diag": (0.0101637, 0.00923838, 0.00111927),
}
_SHANK_INERTIA_B = {
    "mass": 0.58842,
    "com": (0.005462, 0.0612528, -0.0806598),
    "quat": (0.992934, 0.115904, -0.00105487, 0.0254421),
    "diag": (0.0101637, 0.00923838, 0.00111927),
}

# Per leg: hip frame in the base, HAA axis/range, thigh frame in the hip, HFE/KFE axis
# sign, the shank's foot-centre offset, and which mirrored inertia set it uses.
LEG_TABLE: Dict[str, dict] = {
    "LF": {
        "hip_pos": (0.2999, 0.104, 0.0),
        "hip_quat": (0.258819, 0.965926, 0.0, 0.0),
        "haa_axis": 1.0,
        "haa_range": (-0.72, 0.49),
        "thigh_pos": (0.0599, -0.0725816, -0.041905),
        "thigh_quat": (0.183013, -0.683013, 0.683013, 0.183013),
        "fe_axis": 1.0,
        "foot": (0.01305, -0.08795, -0.31547),
        "hip_i": _HIP_INERTIA_A,
        "thigh_i": _THIGH_INERTIA_A,
        "shank_i": _SHANK_INERTIA_A,
    },
    "RF": {
        "hip_pos": (0.2999, -0.104, 0.0),
        "hip_quat": (0.258819, -0.965926, 0.0, 0.0),
        "haa_axis": 1.0,
        "haa_range": (-0.49, 0.72),
        "thigh_pos": (0.0599, 0.0725816, -0.041905),
        "thigh_quat": (0.183013, 0.683013, 0.683013, -0.183013),
        "fe_axis": -1.0,
        "foot": (0.01305, 0.08795, -0.31547),
        "hip_i": _HIP_INERTIA_B,
        "thigh_i": _THIGH_INERTIA_B,
        "shank_i": _SHANK_INERTIA_B,
    },
    "LH": {
        "hip_pos": (-0.2999, 0.104, 0.0),
        "hip_quat": (0.0, 0.0, 0.965926, -0.258819),
        "haa_axis": -1.0,
        "haa_range": (-0.72, 0.49),
        "thigh_pos": (0.0599, 0.0725816, -0.041905),
        "thigh_quat": (0.183013, 0.683013, 0.683013, -0.183013),
        "fe_axis": 1.0,
        "foot": (0.01305, 0.08795, -0.31547),
        "hip_i": _HIP_INERTIA_B,
        "thigh_i": _THIGH_INERTIA_B,
        "shank_i": _SHANK_INERTIA_B,
    },
    "RH": {
        "hip_pos": (-0.2999, -0.104, 0.0),
        "hip_quat": (0.0, 0.0, -0.965926, -0.258819),
        "haa_axis": -1.0,
        "haa_range": (-0.49, 0.72),
        "thigh_pos": (0.0599, -0.0725816, -0.041905),
        "thigh_quat": (-0.183013, 0.683013, -0.683013, -0.183013),
        "fe_axis": -1.0,
        "foot": (0.01305, -0.08795, -0.31547),
        "hip_i": _HIP_INERTIA_A,
        "thigh_i": _THIGH_INERTIA_A,
        "shank_i": _SHANK_INERTIA_A,
    },
}
KNEE_POS = (0.1003, 0.0, -0.285)  # shank joint in the thigh frame
FULL_RANGE = (-9.42478, 9.42478)

# Standing pose: (HAA, HFE, KFE) per leg; front legs bend one way, hind legs the other.
STANDING_JOINTS = (
    0.0,
    0.5235987755982988,
    -0.7853981,  # LF
    0.0,
    0.5235987755982988,
    -0.7853981,  # RF
    0.0,
    -0.5235987755982988,
    0.7853981,  # LH
    0.0,
    -0.5235987755982988,
    0.7853981,
)  # RH
STANDING_HEIGHT = 0.56  # base height of the keyframe over flat ground: feet just touching
# Base height over flat ground 3 s after the standing keyframe under the PD actuators at the
# standing targets (the kp=100 position servos sag ~4 cm under the robot's weight); tests
# re-measure it with MuJoCo's C engine: 0.514 m with mujoco 4.1.0, 0.500 m with 4.2.0 (whose
# height-field collision keeps 4 contacts where 4.1.0 kept 8). Without a policy the stance
# keeps widening slowly (about 0.45 m after 12 s with either version): the policy holds it.
SETTLED_BASE_HEIGHT = 0.507
SETTLED_TOLERANCE = 0.012  # m: covers the MuJoCo versions above

ACTUATOR = {"kp": 100.0, "ctrlrange": (-6.28, 6.28), "forcerange": (-80.0, 80.0)}
JOINT_DAMPING = 1.0
# Foot contact: the reference's soft solimp, but with dmax 0.99 instead of 1. At dmax 1 a foot
# sunk past the 3.1 cm width gets impedance 0.9999 (constraint D ~1e6, ~1e5 x a normal
# contact's) and MJX's float32 Newton step (a Cholesky of M + J'DJ) returns NaN: 9% of the
# ended rollouts of a CPU collection blew up that way while the robot walked upright.
# MuJoCo's float64 C engine steps the same state. 0.99 bounds D at ~1.7e4; below the width
# the impedance curve moves by at most 1%.
FOOT = {
    "radius": 0.03,
    "friction": (0.8, 0.02, 0.01),
    "solimp": (0.015, 0.99, 0.031),
    "solref": (0.02, 1.0),
}
BASE_SPHERES = (
    (-0.45, 0.0, 0.0),
    (-0.225, 0.0, 0.0),
    (0.0, 0.0, 0.0),
    (0.225, 0.0, 0.0),
    (0.45, 0.0, 0.0),
)
BASE_SPHERE_RADIUS = 0.09
KNEE_RADIUS = 0.05


def _v(x: Sequence[float]) -> str:
  return " ".join(f"{float(a):.9g}" for a in x)


def _inertial(i) -> str:
  return (
      f'<inertial mass="{i["mass"]}" pos="{_v(i["com"])}" quat="{_v(i["quat"])}" '
      f'diaginertia="{_v(i["diag"])}"/>'
  )


def _collide(enabled: bool = True) -> str:
  return f'contype="{int(enabled)}" conaffinity="0" group="3"'


def _leg(name: str, body_collision: bool) -> str:
  t = LEG_TABLE[name]
  fx, fy, fz = t["foot"]
  foot_attrs = (
      f'type="sphere" size="{FOOT["radius"]}" pos="{_v(t["foot"])}" priority="1" condim="3" '
      f'friction="{_v(FOOT["friction"])}" solimp="{_v(FOOT["solimp"])}" '
      f'solref="{_v(FOOT["solref"])}"'
  )
  return f"""
      <body name="{name}_HIP" pos="{_v(t['hip_pos'])}" quat="{_v(t['hip_quat'])}">
        {_inertial(t['hip_i'])}
        <joint name="{name}_HAA" axis="{_v((t['haa_axis'], 0, 0))}" range="{_v(t['haa_range'])}"/>
        <geom class="visual" type="capsule" fromto="0 0 0 {_v(t['thigh_pos'])}" size="0.06" rgba="0.8 0.1 0.1 1"/>
        <body name="{name}_THIGH" pos="{_v(t['thigh_pos'])}" quat="{_v(t['thigh_quat'])}">
          {_inertial(t['thigh_i'])}
          <joint name="{name}_HFE" axis="{_v((t['fe_axis'], 0, 0))}" range="{_v(FULL_RANGE)}"/>
          <geom class="visual" type="capsule" fromto="0 0 0 {_v(KNEE_POS)}" size="0.045" rgba="0.2 0.2 0.2 1"/>
          <geom name="{name}_KNEE" type="sphere" size="{KNEE_RADIUS}" pos="{_v(KNEE_POS)}" {_collide(body_collision)}/>
          <body name="{name}_SHANK" pos="{_v(KNEE_POS)}">
            {_inertial(t['shank_i'])}
            <joint name="{name}_KFE" axis="{_v((t['fe_axis'], 0, 0))}" range="{_v(FULL_RANGE)}"/>
            <geom class="visual" type="capsule" fromto="0 0 0 {_v((fx, fy, fz))}" size="0.025" rgba="0.2 0.2 0.2 1"/>
            <geom name="{name}_FOOT" {foot_attrs} {_collide()}/>
            <site name="{name}_foot_site" pos="{_v(t['foot'])}" size="0.01"/>
          </body>
        </body>
      </body>"""


def robot_body_xml(body_collision: bool = True) -> str:
  """The ``<body name="base">`` element (freejoint, legs, lidar site) as an MJCF string.

  ``body_collision=False`` keeps the base and knee spheres (the fall rule measures their
  clearance) but takes them out of collision, leaving the four feet as the only contacts."""
  spheres = "\n".join(
      f'      <geom name="base_col{i}" type="sphere" size="{BASE_SPHERE_RADIUS}" pos="{_v(p)}" {_collide(body_collision)}/>'
      for i, p in enumerate(BASE_SPHERES)
  )
  cage = LIDAR_CAGE
  return f"""
    <body name="base" pos="0 0 {STANDING_HEIGHT + 0.06}">
      <freejoint name="root"/>
      <inertial mass="{BASE['mass']}" pos="{_v(BASE['com'])}" quat="{_v(BASE['inertia_quat'])}" diaginertia="{_v(BASE['diaginertia'])}"/>
      <geom class="visual" type="box" size="0.29 0.07 0.09" rgba="0.9 0.6 0.1 1"/>
      <geom class="visual" type="box" size="0.055 0.07 0.09" pos="0.4695 0 0" rgba="0.15 0.15 0.15 1"/>
      <geom class="visual" type="box" size="0.055 0.07 0.09" pos="-0.4695 0 0" rgba="0.15 0.15 0.15 1"/>
      <geom class="visual" type="cylinder" size="{cage['radius']} {cage['half_height']}" pos="{_v(cage['pos'])}" rgba="0.1 0.1 0.1 1"/>
{spheres}
      <site name="lidar" pos="{_v(LIDAR_SITE)}" size="0.02"/>
      <site name="imu" pos="0 0 0" size="0.01"/>{''.join(_leg(n, body_collision) for n in LEGS)}
    </body>"""


def actuators_xml() -> str:
  a = ACTUATOR
  return "\n".join(
      f'    <position name="{j}" joint="{j}" kp="{a["kp"]}" ctrlrange="{_v(a["ctrlrange"])}" '
      f'forcerange="{_v(a["forcerange"])}"/>'
      for j in JOINTS
  )
