"""Puts the ANYmal C on an MJX height-field terrain.

``build_scene`` returns a :class:`Scene` holding the ``mujoco.MjModel``, the ``mjx.Model``
and the ids everything downstream needs. The terrain is one ``hfield`` geom at the
origin; its vertical range ``[z_min, z_max]`` is fixed per scene and each env's heights
(world metres) map onto it with :func:`hfield_data`. Per-env terrain: vmap over a batch
of ``hfield_data`` arrays and ``model.replace(hfield_data=...)`` inside the vmapped
function, so one compiled step serves every terrain (see :func:`batched_step`).
"""

from __future__ import annotations

import dataclasses
from typing import Optional, Tuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from superedge_jax.sim.scene import anymal_c
from superedge_jax.sim.terrain.heightfield import HeightField, grid_shape

BACKENDS = ("jax", "warp")  # mjx.put_model's impl


@dataclasses.dataclass(frozen=True)
class SceneConfig:
  """The MuJoCo scene: terrain grid and height range, timestep, solver, collision set."""

  size: Tuple[float, float] = (10.0, 10.0)  # terrain half extents, m
  cell: float = 0.1  # terrain grid spacing, m
  z_min: float = -1.0  # lowest height the terrain may take, m
  z_max: float = 2.5  # highest height the terrain may take, m
  base_depth: float = 0.5  # hfield box depth below z_min, m
  timestep: float = 0.004
  iterations: int = 4  # 4, not 1: MJX with 1 iteration keeps oscillating
  ls_iterations: int = 4
  solver: str = "Newton"  # MuJoCo's constraint solver: "Newton" or "CG"
  impratio: float = 100.0
  body_collision: bool = True  # False: feet-only contacts (policy training)
  backend: str = "jax"  # MJX implementation: "jax" (every env its own terrain) or "warp"

  def validate(self):
    grid_shape(self.size, self.cell)
    if not self.z_max > self.z_min:
      raise ValueError(f"scene z_max={self.z_max} must exceed z_min={self.z_min}")
    if self.z_min > 0 or self.z_max < 0:
      raise ValueError(
          f"scene height range [{self.z_min}, {self.z_max}] must contain 0 (the start area)"
      )
    for name in ("timestep", "base_depth"):
      if not getattr(self, name) > 0:
        raise ValueError(f"scene {name} must be > 0, got {getattr(self, name)}")
    if self.solver not in ("Newton", "CG"):
      raise ValueError(f"scene solver must be one of ['CG', 'Newton'], got {self.solver!r}")
    for name in ("iterations", "ls_iterations"):
      if int(getattr(self, name)) < 1:
        raise ValueError(f"scene {name} must be >= 1, got {getattr(self, name)}")
    if self.backend not in BACKENDS:
      raise ValueError(f"scene backend must be one of {list(BACKENDS)}, got {self.backend!r}")
    return self


def scene_xml(cfg: SceneConfig) -> str:
  rows, cols = grid_shape(cfg.size, cfg.cell)
  return f"""<mujoco model="anymal_c_terrain">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{cfg.timestep}" iterations="{cfg.iterations}" ls_iterations="{cfg.ls_iterations}"
          solver="{cfg.solver}" cone="pyramidal" impratio="{cfg.impratio}">
    <flag eulerdamp="disable"/>
  </option>
  <default>
    <joint damping="{anymal_c.JOINT_DAMPING}"/>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="2"/>
    </default>
  </default>
  <asset>
    <hfield name="terrain" nrow="{rows}" ncol="{cols}"
            size="{cfg.size[0]} {cfg.size[1]} {cfg.z_max - cfg.z_min} {cfg.base_depth}"/>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.35 0.4 0.45" rgb2="0.45 0.5 0.55" width="256" height="256"/>
    <material name="ground" texture="grid" texrepeat="20 20" texuniform="false"/>
  </asset>
  <worldbody>
    <light pos="0 0 6" dir="0 0 -1" directional="true"/>
    <geom name="terrain" type="hfield" hfield="terrain" pos="0 0 {cfg.z_min}" material="ground"
          contype="0" conaffinity="1" condim="3" friction="1.0 0.005 0.0001"/>
{anymal_c.robot_body_xml(cfg.body_collision)}
  </worldbody>
  <actuator>
{anymal_c.actuators_xml()}
  </actuator>
  <keyframe>
    <key name="standing" qpos="0 0 {anymal_c.STANDING_HEIGHT} 1 0 0 0 {' '.join(str(q) for q in anymal_c.STANDING_JOINTS)}"
         ctrl="{' '.join(str(q) for q in anymal_c.STANDING_JOINTS)}"/>
  </keyframe>
</mujoco>
"""


@dataclasses.dataclass(frozen=True)
class Scene:
  """A built scene: the C and MJX models of the ANYmal C on its height field, and ids of note."""

  cfg: SceneConfig
  mj_model: mujoco.MjModel
  mjx_model: mjx.Model
  terrain_geom: int
  base_body: int
  lidar_site: int
  foot_geoms: Tuple[int, ...]
  base_geoms: Tuple[int, ...]
  knee_geoms: Tuple[int, ...]
  qpos_standing: np.ndarray
  ctrl_standing: np.ndarray

  @property
  def hfield_shape(self):
    return grid_shape(self.cfg.size, self.cfg.cell)


def build_scene(
    cfg: Optional[SceneConfig] = None, heightfield: Optional[HeightField] = None
) -> Scene:
  """Compiles the scene on ``heightfield`` (default: flat ground at z = 0)."""
  cfg = (cfg or SceneConfig()).validate()
  mj_model = mujoco.MjModel.from_xml_string(scene_xml(cfg))
  if heightfield is None:  # flat ground at z = 0 (MuJoCo's zero data would sit at z_min)
    heightfield = HeightField(jnp.zeros(grid_shape(cfg.size, cfg.cell)), cfg.size, cfg.cell)
  set_terrain(mj_model, heightfield, cfg)
  name = lambda t, n: mujoco.mj_name2id(mj_model, t, n)
  G = mujoco.mjtObj.mjOBJ_GEOM
  key = mj_model.key("standing")
  return Scene(
      cfg=cfg,
      mj_model=mj_model,
      mjx_model=put_model(mj_model, cfg.backend),
      terrain_geom=name(G, "terrain"),
      base_body=name(mujoco.mjtObj.mjOBJ_BODY, "base"),
      lidar_site=name(mujoco.mjtObj.mjOBJ_SITE, "lidar"),
      foot_geoms=tuple(name(G, f"{l}_FOOT") for l in anymal_c.LEGS),
      base_geoms=tuple(name(G, f"base_col{i}") for i in range(len(anymal_c.BASE_SPHERES))),
      knee_geoms=tuple(name(G, f"{l}_KNEE") for l in anymal_c.LEGS),
      qpos_standing=np.array(key.qpos),
      ctrl_standing=np.array(key.ctrl),
  )


def put_model(mj_model: mujoco.MjModel, backend: str) -> mjx.Model:
  """The MJX model under ``backend`` (``SceneConfig.backend``) on the first local device."""
  try:
    return mjx.put_model(mj_model, device=jax.local_devices()[0], impl=backend)
  except RuntimeError as e:  # MJX raises RuntimeError when warp-lang is missing
    raise ValueError(
        f"scene backend={backend!r} cannot be used here ({e}); allowed: {list(BACKENDS)}, "
        f"'jax' needs nothing beyond mujoco-mjx"
    ) from e


def check_heights(heights, cfg: SceneConfig, what: str = "terrain") -> None:
  """Raises if concrete heights fall outside the scene's [z_min, z_max] or are not finite."""
  h = np.asarray(heights)
  if not np.all(np.isfinite(h)):
    raise ValueError(f"{what} heights contain NaN or inf")
  if h.min() < cfg.z_min - 1e-6 or h.max() > cfg.z_max + 1e-6:
    raise ValueError(
        f"{what} heights span [{h.min():.3f}, {h.max():.3f}] m, outside the scene range "
        f"[z_min={cfg.z_min}, z_max={cfg.z_max}]; widen SceneConfig.z_min/z_max"
    )


def widened(cfg: SceneConfig, lo: float, hi: float) -> SceneConfig:
  """``cfg`` with its height range widened (never narrowed) to hold heights in [lo, hi]."""
  return dataclasses.replace(cfg, z_min=min(cfg.z_min, float(lo)), z_max=max(cfg.z_max, float(hi)))


def scene_config_for(dist, **kw) -> SceneConfig:
  """The scene config of a terrain distribution's grid (``kw``: other SceneConfig fields), its
  height range widened to the distribution's."""
  return widened(SceneConfig(size=tuple(dist.size), cell=dist.cell, **kw), *dist.height_bounds())


def check_distribution(dist, cfg: SceneConfig) -> None:
  """Static check that a terrain distribution fits the scene (grid and height range)."""
  if tuple(dist.size) != tuple(cfg.size) or abs(dist.cell - cfg.cell) > 1e-9:
    raise ValueError(
        f"terrain distribution {dist.name!r} has size={dist.size}, cell={dist.cell} but "
        f"the scene has size={cfg.size}, cell={cfg.cell}"
    )
  lo, hi = dist.height_bounds()
  if lo < cfg.z_min or hi > cfg.z_max:
    raise ValueError(
        f"terrain distribution {dist.name!r} reaches heights [{lo:.3f}, {hi:.3f}] m, outside "
        f"the scene range [z_min={cfg.z_min}, z_max={cfg.z_max}]"
    )


def hfield_data(heights: jax.Array, cfg: SceneConfig) -> jax.Array:
  """World heights (rows, cols) -> MuJoCo's flat, normalised ``hfield_data`` (jittable)."""
  h = (jnp.asarray(heights, jnp.float32) - cfg.z_min) / (cfg.z_max - cfg.z_min)
  return h.reshape(h.shape[:-2] + (-1,))


def set_terrain(mj_model: mujoco.MjModel, hf: HeightField, cfg: SceneConfig) -> None:
  """Writes a HeightField into a C ``MjModel`` (for the C engine, mj_ray, rendering)."""
  if tuple(hf.shape) != grid_shape(cfg.size, cfg.cell):
    raise ValueError(
        f"heightfield shape {hf.shape} does not match the scene grid "
        f"{grid_shape(cfg.size, cfg.cell)}"
    )
  check_heights(hf.data, cfg)
  mj_model.hfield_data[:] = np.asarray(hfield_data(hf.data, cfg))


def with_terrain(model: mjx.Model, hdata: jax.Array) -> mjx.Model:
  """The MJX model with one env's terrain (flat normalised data from :func:`hfield_data`).

  Only the JAX backend: MJX's Warp implementation does not batch ``hfield_data``, so under
  ``vmap`` every env would silently step on env 0's terrain; this refuses instead."""
  if getattr(model, "impl", mjx.Impl.JAX) != mjx.Impl.JAX:
    raise ValueError(
        f"scene backend={model.impl.name.lower()!r} does not take per-env terrain "
        "(MJX's Warp implementation reads one hfield_data for every env); use backend='jax'"
    )
  return model.replace(hfield_data=hdata)


def standing_data(scene: Scene, ground_height=0.0) -> mjx.Data:
  """MJX data at the standing keyframe, base raised by ``ground_height`` (may be traced)."""
  qpos = jnp.asarray(scene.qpos_standing, jnp.float32).at[2].add(ground_height)
  d = mjx.make_data(scene.mjx_model)
  d = d.replace(qpos=qpos, ctrl=jnp.asarray(scene.ctrl_standing, jnp.float32))
  # Commit every leaf to a device: a mix of NumPy and uncommitted leaves would make the
  # first jitted step compile for other input shardings than every later step.
  return jax.device_put(d, jax.devices()[0])


def step_n(model: mjx.Model, data: mjx.Data, n_substeps: int) -> mjx.Data:
  """``n_substeps`` MJX physics steps of one env (one control step). Not jitted on its own
  (unlike :data:`kinematics`): with the model as a jitted function's argument, the label
  bound's warm-up and the envs' own replan period, two programs that agree bit for bit with
  the step inline, differ in the last bits of their float sums."""
  return jax.lax.fori_loop(0, n_substeps, lambda _, d: mjx.step(model, d), data)


# jitted at module level with the model as an argument: a program traced after another of the
# same shapes in one process (the collectors of other settings, the replays, the suite's tests)
# reuses the traced forward kinematics of a reset instead of tracing MJX again
kinematics = jax.jit(mjx.kinematics)  # body and geom poses from qpos


def batched_step(scene: Scene, n_substeps: int = 1):
  """A function ``(hdata[B, rows*cols], data[B]) -> data[B]`` running ``n_substeps`` MJX steps."""
  model = scene.mjx_model

  def one(hdata, d):
    return step_n(with_terrain(model, hdata), d, n_substeps)

  return jax.vmap(one)
