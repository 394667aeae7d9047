"""A GIF of a few robots from a collection chunk, with MuJoCo's offscreen renderer.

Each robot gets its own panel: its terrain, the robot at every sample (0.1 s by default),
the K edges its latest plan is judging (green: labelled traversable, red: the robot fell
there, grey: dropped, e.g. too few samples) and its goal. Rendering needs an OpenGL
backend chosen with ``MUJOCO_GL`` before ``mujoco`` is imported: ``egl`` (GPU drivers or
Mesa's ``libegl1``; headless) or ``osmesa`` (``libosmesa6``, software). Where none works
:func:`render_rollouts` raises :class:`RenderUnavailable` with the reason.
"""

from __future__ import annotations

import os
from pathlib import Path

import mujoco
import numpy as np

from superedge_jax.sim import scene as sim_scene
from superedge_jax.sim import terrain


class RenderUnavailable(RuntimeError):
  """No offscreen OpenGL context could be made (the message says why)."""

  pass


def _renderer(m, height: int, width: int):
  """MuJoCo's offscreen renderer for model ``m``, or :class:`RenderUnavailable` with the reason."""
  try:
    return mujoco.Renderer(m, int(height), int(width))
  except Exception as err:  # no GL context for this backend
    raise RenderUnavailable(
        f"MuJoCo offscreen rendering failed with MUJOCO_GL="
        f"{os.environ.get('MUJOCO_GL', '(unset)')}: {err}"
    ) from err


def check_available(width: int = 64, height: int = 48) -> None:
  """Raises :class:`RenderUnavailable` (with the reason) where MuJoCo's offscreen renderer
  cannot start, so that a caller can skip the work of a video before doing it."""
  m = mujoco.MjModel.from_xml_string(
      "<mujoco><worldbody><geom size='1 1 0.1' type='plane'/></worldbody></mujoco>"
  )
  _renderer(m, height, width).close()


def _edge_geom(scn, a, b, za, zb, rgba, width=0.04):
  if scn.ngeom >= scn.maxgeom:
    return
  g = scn.geoms[scn.ngeom]
  mujoco.mjv_initGeom(
      g,
      mujoco.mjtGeom.mjGEOM_CAPSULE,
      np.zeros(3),
      np.zeros(3),
      np.eye(3).ravel(),
      np.asarray(rgba, np.float32),
  )
  mujoco.mjv_connector(
      g,
      mujoco.mjtGeom.mjGEOM_CAPSULE,
      width,
      np.array([a[0], a[1], za]),
      np.array([b[0], b[1], zb]),
  )
  scn.ngeom += 1


def _sphere(scn, p, r, rgba):
  if scn.ngeom >= scn.maxgeom:
    return
  mujoco.mjv_initGeom(
      scn.geoms[scn.ngeom],
      mujoco.mjtGeom.mjGEOM_SPHERE,
      np.array([r, 0, 0]),
      np.asarray(p, float),
      np.eye(3).ravel(),
      np.asarray(rgba, np.float32),
  )
  scn.ngeom += 1


def _rollout0(samples, e: int, seconds=None) -> tuple:
  """Env ``e``'s joint positions and times over its first rollout (its first ``seconds``)."""
  ok = np.asarray(samples.valid[e]) & (np.asarray(samples.rid[e]) == 0)
  if seconds is not None:
    ok &= np.asarray(samples.time[e]) <= float(seconds) + 1e-6
  return np.asarray(samples.qpos[e])[ok], np.asarray(samples.time[e])[ok]


# the GIF's legend: each edge colour and the goal's, as drawn above
LEGEND = (
    ((230, 26, 26), "edge: the robot failed there"),
    ((26, 204, 51), "edge: traversed"),
    ((153, 153, 153), "edge: dropped (too few samples)"),
    ((51, 102, 255), "goal"),
)


def legend_strip(width: int, height: int = 22) -> np.ndarray:
  """(height, width, 3) uint8: the GIF's legend, a swatch and a name for each colour."""
  from PIL import Image, ImageDraw

  img = Image.new("RGB", (width, height), (255, 255, 255))
  draw = ImageDraw.Draw(img)
  x = 4
  for rgb, name in LEGEND:
    draw.rectangle([x, 6, x + 10, 16], fill=rgb)
    draw.text((x + 14, 5), name, fill=(0, 0, 0))
    x += 14 + int(draw.textlength(name)) + 12
  return np.asarray(img)


def render_rollouts(
    col,
    chunk_key,
    edges,
    samples,
    lab,
    path,
    robots=2,
    width=320,
    height=240,
    fps=10,
    log=None,
    seconds=None,
) -> Path:
  """Renders rollout 0 of the first ``robots`` envs of a chunk run with ``col.cfg.trace``
  (its first ``seconds`` when given; ``edges``, ``samples`` and ``lab`` may hold only the
  first envs); ``log`` hears one line per robot (its frames) as the rendering goes."""
  from PIL import Image

  from superedge_jax.rollout import collect

  if samples.qpos.shape[-1] == 0:
    raise ValueError("render_rollouts needs a chunk collected with CollectConfig(trace=True)")
  robots = min(int(robots), col.cfg.num_envs, samples.qpos.shape[0])
  panels = []
  K = col.cfg.lookahead_edges
  for e in range(robots):
    hf = collect.first_terrain(col, chunk_key, e)
    scene = sim_scene.build_scene(col.scene.cfg, hf)
    m = scene.mj_model
    r = _renderer(m, height, width)
    d = mujoco.MjData(m)
    q, t = _rollout0(samples, e, seconds)
    if log is not None:
      log(f"video: rendering robot {e + 1} of {robots}: {len(q)} frames of {width} x {height}")
    a, b = np.asarray(edges.a[e]), np.asarray(edges.b[e])  # (R, K, 2)
    t_plan, rid = np.asarray(edges.t_plan[e])[:, 0], np.asarray(edges.rid[e])[:, 0]
    valid = np.asarray(edges.valid[e])
    keep = np.asarray(lab.keep[e]).reshape(-1, K)
    label = np.asarray(lab.label[e]).reshape(-1, K)
    goal = np.asarray(collect.first_goal(col, chunk_key, e))
    ground = lambda p: float(terrain.height_at(hf, float(p[0]), float(p[1])))
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.distance, cam.elevation, cam.azimuth = 5.0, -35.0, 135.0
    frames = []
    for qi, ti in zip(q, t):
      d.qpos[:] = qi
      mujoco.mj_forward(m, d)
      cam.lookat[:] = qi[:3]
      r.update_scene(d, cam)
      plans = np.nonzero((rid == 0) & (t_plan <= ti + 1e-6))[0]
      if len(plans):
        p = plans[-1]
        for k in range(K):
          if not valid[p, k]:
            continue
          rgba = (
              (0.6, 0.6, 0.6, 0.8)
              if not keep[p, k]
              else ((0.9, 0.1, 0.1, 0.9) if label[p, k] else (0.1, 0.8, 0.2, 0.9))
          )
          _edge_geom(
              r.scene, a[p, k], b[p, k], ground(a[p, k]) + 0.05, ground(b[p, k]) + 0.05, rgba
          )
      _sphere(r.scene, (goal[0], goal[1], ground(goal) + 0.3), 0.15, (0.2, 0.4, 1.0, 0.9))
      frames.append(r.render().copy())
    r.close()
    if not frames:
      frames = [np.zeros((height, width, 3), np.uint8)]
    panels.append(frames)
  n = max(len(f) for f in panels)
  tiles = [np.concatenate([f[min(i, len(f) - 1)] for f in panels], axis=1) for i in range(n)]
  strip = legend_strip(tiles[0].shape[1])
  tiles = [np.concatenate([x[..., :3], strip], axis=0) for x in tiles]
  path = Path(path)
  path.parent.mkdir(parents=True, exist_ok=True)
  imgs = [Image.fromarray(x) for x in tiles]
  imgs[0].save(path, save_all=True, append_images=imgs[1:], duration=int(1000 / fps), loop=0)
  return path
