"""Pure pursuit on a path polyline, and goal-reached / stuck detection.

``pure_pursuit`` maps a base pose and a padded path to a (forward speed, yaw rate) command
inside the locomotion policy's command range. Written for one env; vmap over envs.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp


@dataclasses.dataclass(frozen=True)
class TrackerConfig:
  """Pure pursuit's look-ahead, speed and yaw-rate limits, and the goal tolerance."""

  lookahead: float = 0.8  # m
  max_speed: float = 1.0  # m/s, policy's forward command limit
  min_speed: float = 0.0  # the slowest forward command while walking, m/s
  max_yaw_rate: float = 1.0  # rad/s, policy's yaw command limit
  turn_slowdown: float = 1.0  # speed scale 1 / (1 + turn_slowdown * |curvature|)
  turn_in_place_angle: float = 1.2  # rad: above this heading error, stop and turn
  goal_slowdown: float = 1.0  # speed <= goal_slowdown * distance to the path end
  yaw_gain: float = 2.0  # yaw rate per rad of heading error when turning in place
  goal_tolerance: float = 0.5  # m

  def validate(self):
    for name in ("lookahead", "max_speed", "max_yaw_rate", "goal_tolerance"):
      if not getattr(self, name) > 0:
        raise ValueError(f"tracker {name} must be > 0, got {getattr(self, name)}")
    if not 0 <= self.min_speed <= self.max_speed:
      raise ValueError(
          f"tracker needs 0 <= min_speed <= max_speed, got {self.min_speed}, {self.max_speed}"
      )
    return self


class Command(NamedTuple):
  """A velocity command for the policy, with the tracking error and the look-ahead point."""

  forward: jax.Array
  yaw_rate: jax.Array
  cross_track: jax.Array  # distance from the base to the path, m
  target: jax.Array  # (2,) the lookahead point


def _project(points, valid, xy):
  """Nearest point on the polyline: (segment index, fraction, distance, arc length)."""
  a, b = points[:-1], points[1:]
  seg_ok = valid[:-1] & valid[1:]
  ab = b - a
  L2 = jnp.maximum(jnp.sum(ab**2, -1), 1e-12)
  t = jnp.clip(jnp.sum((xy - a) * ab, -1) / L2, 0.0, 1.0)
  d = jnp.linalg.norm(a + t[:, None] * ab - xy, axis=-1)
  d = jnp.where(seg_ok, d, jnp.inf)
  i = jnp.argmin(d)
  seg_len = jnp.where(seg_ok, jnp.sqrt(L2), 0.0)
  cum = jnp.concatenate([jnp.zeros(1), jnp.cumsum(seg_len)])
  return i, t[i], d[i], cum[i] + t[i] * seg_len[i], cum, seg_len


def point_at(points, cum, seg_len, s):
  """Point at arc length ``s`` along the polyline (clamped to its ends)."""
  total = cum[-1]
  s = jnp.clip(s, 0.0, total)
  # side="left": on a padded path (zero-length segments after the last node) the point at
  # the full length is the last valid node, not the padding
  i = jnp.clip(jnp.searchsorted(cum, s, side="left") - 1, 0, points.shape[0] - 2)
  frac = jnp.where(seg_len[i] > 0, (s - cum[i]) / jnp.maximum(seg_len[i], 1e-12), 0.0)
  return points[i] + frac * (points[i + 1] - points[i])


def pure_pursuit(pose, path_xy, path_valid, cfg: TrackerConfig) -> Command:
  """``pose`` = (x, y, yaw); ``path_xy`` (L, 2) with ``path_valid`` (L,) a prefix mask."""
  xy, yaw = pose[:2], pose[2]
  path_xy = jnp.where(path_valid[:, None], path_xy, path_xy[0])
  n_valid = jnp.sum(path_valid)
  # a single-node path: pursue that node
  pts = jnp.where(
      (n_valid == 1) & (jnp.arange(path_xy.shape[0]) == 1)[:, None], path_xy[0], path_xy
  )
  ok = path_valid | ((n_valid == 1) & (jnp.arange(path_xy.shape[0]) == 1))
  _, _, dist, s_near, cum, seg_len = _project(pts, ok, xy)
  target = point_at(pts, cum, seg_len, s_near + cfg.lookahead)
  end = point_at(pts, cum, seg_len, cum[-1])
  delta = target - xy
  c, s = jnp.cos(yaw), jnp.sin(yaw)
  lx = c * delta[0] + s * delta[1]
  ly = -s * delta[0] + c * delta[1]
  ld = jnp.maximum(jnp.hypot(lx, ly), 1e-6)
  alpha = jnp.arctan2(ly, lx)
  kappa = 2.0 * jnp.sin(alpha) / ld
  to_end = jnp.linalg.norm(end - xy)
  v = cfg.max_speed / (1.0 + cfg.turn_slowdown * jnp.abs(kappa))
  v = jnp.minimum(v, cfg.goal_slowdown * to_end)
  turn = jnp.abs(alpha) > cfg.turn_in_place_angle
  v = jnp.where(turn, 0.0, jnp.clip(v, cfg.min_speed, cfg.max_speed))
  wz = jnp.where(turn, cfg.yaw_gain * alpha, v * kappa)
  wz = jnp.clip(wz, -cfg.max_yaw_rate, cfg.max_yaw_rate)
  arrived = to_end < 0.05
  return Command(jnp.where(arrived, 0.0, v), jnp.where(arrived, 0.0, wz), dist, target)


def goal_reached(xy, goal_xy, tolerance) -> jax.Array:
  return jnp.linalg.norm(jnp.asarray(xy) - jnp.asarray(goal_xy)) <= tolerance


class StuckState(NamedTuple):
  """Where and when the robot last made progress (for the stuck rule)."""

  anchor: jax.Array  # (2,) position when progress was last made
  anchor_time: jax.Array  # () time of that position, s


def init_stuck(xy, time=0.0) -> StuckState:
  return StuckState(jnp.asarray(xy, jnp.float32), jnp.asarray(time, jnp.float32))


def update_stuck(state: StuckState, xy, time, min_progress: float, window: float):
  """(new state, stuck flag): stuck when the base stayed within ``min_progress`` of its
  anchor for longer than ``window`` seconds."""
  moved = jnp.linalg.norm(jnp.asarray(xy) - state.anchor) > min_progress
  new = StuckState(
      jnp.where(moved, jnp.asarray(xy, jnp.float32), state.anchor),
      jnp.where(moved, jnp.asarray(time, jnp.float32), state.anchor_time),
  )
  return new, (~moved) & (time - state.anchor_time > window)
