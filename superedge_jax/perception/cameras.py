"""Near-field depth cameras, cast with the lidar's exact height-field caster.

A depth camera is a pinhole grid of rays: ``width x height`` pixel centres spread over the
horizontal and vertical fields of view (Intel RealSense D435 class: 87 x 58 deg, depth
from 0.3 m to a few metres), subsampled from the sensor's native resolution so that the
cost stays small. Each ray's return is the nearest terrain hit (the robot's body does not
block rays, as for the lidar); a pixel is valid when its *depth* (the distance along the
optical axis, what a stereo camera measures) lies in ``[min_depth, max_depth]``. Depth noise
grows with the square of the depth, as a stereo camera's does: its standard deviation is
``depth_noise`` metres at 1 m.

Mounts (``MOUNTS``): the ANYmal C carries four such cameras, front, back, left and right,
each pitched 30 deg down. Their optical centres and orientations in the base frame are the
depth-camera geoms of MuJoCo Menagerie's ``anybotics_anymal_c/anymal_c.xml`` (derived by its
authors from ANYbotics' ``anymal_c_simple_description``): front ``(0.46165, 0, -0.0292)``
with quaternion ``(0.965926, 0, 0.258819, 0)``, back ``(-0.46165, 0, -0.0292)``, left and
right ``(0, +-0.07646, 0.02905)``; the quaternions are yaw 0 / 180 / 90 / -90 deg about z
after a 30 deg pitch about y, zero roll. The optical axis is taken as the geom frame's +x
(the front camera's then looks 30 deg below the heading) and the image's horizontal as its y.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from superedge_jax.perception import lidar
from superedge_jax.sim.rotations import quat_to_mat
from superedge_jax.sim.terrain.heightfield import HeightField

# (x, y, z, yaw_deg, pitch_deg) per camera in the base frame; pitch > 0 looks down
_FRONT = (0.46165, 0.0, -0.0292, 0.0, 30.0)
_BACK = (-0.46165, 0.0, -0.0292, 180.0, 30.0)
_LEFT = (0.0, 0.07646, 0.02905, 90.0, 30.0)
_RIGHT = (0.0, -0.07646, 0.02905, -90.0, 30.0)
MOUNTS = {
    "anymal_c": (_FRONT, _BACK, _LEFT, _RIGHT),
    "anymal_c_front": (_FRONT,),
    "anymal_c_front_back": (_FRONT, _BACK),
}


@dataclasses.dataclass(frozen=True)
class CameraConfig:
  """Depth cameras (defaults: the ANYmal C's four, RealSense D435 class, 32 x 18 rays each)."""

  mounts: str = "anymal_c"  # a key of MOUNTS
  hfov_deg: float = 87.0  # horizontal field of view, deg
  vfov_deg: float = 58.0  # vertical field of view, deg
  width: int = 32  # rays per image row (the sensor's 848 columns subsampled)
  height: int = 18  # rays per image column (of 480 rows)
  min_depth: float = 0.3  # returns nearer than this are dropped, m
  max_depth: float = 3.0  # returns farther than this are misses, m
  every: int = 1  # scan periods (collect.lidar_every control steps) between frames
  depth_noise: float = 0.0  # std of the depth noise at 1 m depth, m; scales with depth^2
  dropout: float = 0.0  # probability that a pixel's return is lost
  method: str = "pooled"  # ray caster, as lidar.method

  def validate(self):
    if self.mounts not in MOUNTS:
      raise ValueError(f"cameras.mounts must be one of {sorted(MOUNTS)}, got {self.mounts!r}")
    for name in ("width", "height", "every"):
      v = getattr(self, name)
      if not isinstance(v, (int, np.integer)) or isinstance(v, bool) or v < 1:
        raise ValueError(f"cameras.{name} must be an integer >= 1, got {v!r}")
    for name in ("hfov_deg", "vfov_deg"):
      if not 0.0 < getattr(self, name) < 180.0:
        raise ValueError(f"cameras.{name} must be in (0, 180), got {getattr(self, name)!r}")
    if not 0.0 <= self.min_depth < self.max_depth:
      raise ValueError(
          f"cameras needs 0 <= min_depth < max_depth, got {self.min_depth}, {self.max_depth}"
      )
    if not 0.0 <= self.dropout < 1.0 or self.depth_noise < 0.0:
      raise ValueError(
          f"cameras.dropout must be in [0, 1) and depth_noise >= 0, got {self.dropout}, "
          f"{self.depth_noise}"
      )
    if self.method not in lidar.METHODS:
      raise ValueError(f"cameras.method must be one of {lidar.METHODS}, got {self.method!r}")
    return self

  @property
  def rays_per_frame(self) -> int:
    """Rays of one frame of all cameras."""
    return len(MOUNTS[self.mounts]) * self.width * self.height


def pixel_rays(cfg: CameraConfig):
  """One camera's unit ray directions in its own frame (x: optical axis, y: image left, z:
  image up), row-major from the top-left pixel, ``(height * width, 3)``, and each ray's
  cosine to the optical axis (depth = range * cosine)."""
  tx, ty = np.tan(np.deg2rad(cfg.hfov_deg) / 2), np.tan(np.deg2rad(cfg.vfov_deg) / 2)
  u = tx * ((2 * np.arange(cfg.width) + 1) / cfg.width - 1)  # image right, at unit depth
  v = ty * ((2 * np.arange(cfg.height) + 1) / cfg.height - 1)  # image down
  V, U = np.meshgrid(v, u, indexing="ij")
  d = np.stack([np.ones_like(U), -U, -V], -1).reshape(-1, 3)
  norm = np.linalg.norm(d, axis=1)
  return (d / norm[:, None]).astype(np.float32), (1.0 / norm).astype(np.float32)


def mount_rotation(yaw_deg: float, pitch_deg: float) -> np.ndarray:
  """Camera frame -> base frame: a pitch about y (down for > 0), then a yaw about z."""
  cy, sy = np.cos(np.deg2rad(yaw_deg)), np.sin(np.deg2rad(yaw_deg))
  cp, sp = np.cos(np.deg2rad(pitch_deg)), np.sin(np.deg2rad(pitch_deg))
  yaw = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
  pitch = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
  return yaw @ pitch


def camera_rays(cfg: CameraConfig):
  """Every camera's rays in the base frame: origins ``(N, 3)``, unit directions ``(N, 3)``
  and cosines to their camera's optical axis ``(N,)``, camera after camera."""
  d, cos = pixel_rays(cfg)
  o, v = [], []
  for x, y, z, yaw, pitch in MOUNTS[cfg.mounts]:
    o.append(np.broadcast_to(np.array([x, y, z], np.float32), d.shape))
    v.append(d @ mount_rotation(yaw, pitch).T.astype(np.float32))
  n = len(MOUNTS[cfg.mounts])
  return np.concatenate(o).astype(np.float32), np.concatenate(v).astype(np.float32), np.tile(cos, n)


def max_ray_length(cfg: CameraConfig) -> float:
  """The longest ray a valid pixel can have: ``max_depth`` over the smallest cosine."""
  return float(cfg.max_depth / pixel_rays(cfg)[1].min()) * (1 + 1e-6)


def _pose_rays(base_pos, base_quat, cfg: CameraConfig):
  """World-frame origins and directions ``(N, 3)`` of every camera's rays at a base pose."""
  o, v, _ = camera_rays(cfg)
  R = quat_to_mat(jnp.asarray(base_quat, jnp.float32))
  return jnp.asarray(base_pos, jnp.float32) + jnp.asarray(o) @ R.T, jnp.asarray(v) @ R.T


def _returns(key, origins, dirs, dist, cfg: CameraConfig) -> lidar.Scan:
  """Depth limits, depth noise and dropout applied to exact ranges; the returns as points."""
  cos = jnp.asarray(camera_rays(cfg)[2])
  k_noise, k_drop = jax.random.split(key)
  depth = dist * cos
  noisy = depth + cfg.depth_noise * depth**2 * jax.random.normal(k_noise, dist.shape)
  keep = jax.random.uniform(k_drop, dist.shape) >= cfg.dropout
  valid = (dist >= 0) & keep & (noisy >= cfg.min_depth) & (noisy <= cfg.max_depth)
  rng = jnp.where(valid, noisy / cos, 0.0)
  return lidar.Scan(origins + dirs * rng[:, None], valid, jnp.where(valid, rng, lidar.MISS))


def frame(key, hf: HeightField, base_pos, base_quat, cfg: CameraConfig, floor=None) -> lidar.Scan:
  """One frame of every camera on a base at ``base_pos`` / ``base_quat`` (w, x, y, z):
  world-frame points, validity and measured ranges along the rays, ``(N,)`` each."""
  o, v = _pose_rays(base_pos, base_quat, cfg)
  dist = lidar.cast_rays(hf, o, v, 0.0, max_ray_length(cfg), floor, method=cfg.method)
  return _returns(key, o, v, dist, cfg)


# jitted at module level with the configuration static: a program traced after another of the
# same shapes in one process reuses this traced cast (as with sim.scene.kinematics)
@functools.partial(jax.jit, static_argnames=("cfg", "floor"))
def frame_batch(
    keys, hfs: HeightField, base_pos, base_quat, cfg: CameraConfig, floor=None
) -> lidar.Scan:
  """:func:`frame` of E envs (keys (E,), fields (E, rows, cols), poses (E, 3) / (E, 4)); with
  ``cfg.method == "pooled"`` the rays of all envs are cast together."""
  if cfg.method != "pooled":
    return jax.vmap(
        lambda k, d, p, q: frame(
            k, HeightField(data=d, size=hfs.size, cell=hfs.cell), p, q, cfg, floor
        )
    )(keys, hfs.data, base_pos, base_quat)
  o, v = jax.vmap(lambda p, q: _pose_rays(p, q, cfg))(base_pos, base_quat)
  dist = lidar.cast_rays_pooled(hfs, o, v, 0.0, max_ray_length(cfg), floor)
  return jax.vmap(lambda k, oo, vv, d: _returns(k, oo, vv, d, cfg))(keys, o, v, dist)
