"""From observations to examples: edge height fields and edge traversal costs.

Edge region: the points whose (x, y) lie within max-norm distance ``R`` of the edge midpoint
(a square of side 2R; the paper calls it "L1" but describes this square frame), either
rotated so that its x axis runs along the edge (``frame="edge"``, the default: the direction
of travel is always +x, and mirroring the rows is the robot's left-right symmetry) or
world-aligned as in the paper (``frame="world"``). The region is binned into ``G x G`` cells; each cell holds the
mean height of its points relative to ``ref_z`` (the robot's base height at plan time),
empty cells hold ``fill``, and a second array holds the point count per cell.

Traversal cost: the mean per-sample locomotion cost over the samples taken after the plan
time whose (x, y) lie within ``corridor_width`` of the edge segment; edges with fewer than
``min_samples`` such samples are dropped (``keep`` is False). The per-sample cost is the
paper's: ``fall_cost`` on the sample where the rollout ends in a fall, 0 otherwise; by default
the sample where it ends *stuck* (no progress for the stuck window) also carries a cost
(``stuck_cost``), since an edge the robot cannot get across is untraversable for the planner
as much as one it falls on. The label is ``mean cost > 0``: the rollout failed on this edge.
``stuck_cost=0`` gives the paper's fall-only labels; the dataset's ``outcome`` field tells the
two failures apart either way.

Everything is written for one edge; vmap over the K edges of a plan and over envs.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from superedge_jax.sim.terrain.heightfield import HeightField, height_at

FRAMES = ("world", "edge")


@dataclasses.dataclass(frozen=True)
class EdgeConfig:
  """An edge's region (a square of half side R around its midpoint, binned G x G), corridor and failure costs."""

  half_side: float = 1.0  # R, m
  grid: int = 16  # G
  frame: str = "edge"  # edge-aligned patches (x along the edge); "world": the paper's
  fill: float = 0.0  # value of empty cells (after subtracting ref_z)
  corridor_width: float = 0.4  # m, for traversal costs
  min_samples: int = 3  # samples in its corridor for an edge to be an example
  fall_cost: float = 10000.0  # cost of the sample where a rollout ends in a fall
  stuck_cost: float = 10000.0  # ... and where it ends stuck (0: fall-only labels, as in the paper)

  def validate(self, terrain_cell: float = None):
    if self.frame not in FRAMES:
      raise ValueError(f"edges.frame must be one of {FRAMES}, got {self.frame!r}")
    if not self.half_side > 0:
      raise ValueError(f"edges.half_side (R) must be > 0, got {self.half_side}")
    if int(self.grid) < 1:
      raise ValueError(f"edges.grid (G) must be >= 1, got {self.grid}")
    if not self.corridor_width > 0 or int(self.min_samples) < 1:
      raise ValueError(
          f"edges.corridor_width must be > 0 and min_samples >= 1, got "
          f"{self.corridor_width}, {self.min_samples}"
      )
    for name in ("fall_cost", "stuck_cost"):
      v = getattr(self, name)
      if not (np.isfinite(v) and v >= 0):
        raise ValueError(f"edges.{name} must be finite and >= 0, got {v!r}")
    if not self.fall_cost > 0:
      raise ValueError(
          f"edges.fall_cost must be > 0 (a fall is the failure labels mark), got {self.fall_cost!r}"
      )
    if terrain_cell is not None and 2 * self.half_side / self.grid < terrain_cell / 4:
      raise ValueError(
          f"edges.grid={self.grid} over 2R={2 * self.half_side} m gives cells of "
          f"{2 * self.half_side / self.grid:.3f} m, under a quarter of the terrain cell "
          f"{terrain_cell} m: most cells would be empty"
      )
    return self


def region_coords(points_xy, a, b, cfg: EdgeConfig):
  """Point coordinates in the edge's region frame (origin at the midpoint)."""
  mid = 0.5 * (a + b)
  d = points_xy - mid
  if cfg.frame == "edge":
    e = b - a
    th = jnp.arctan2(e[1], e[0])
    c, s = jnp.cos(th), jnp.sin(th)
    d = jnp.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1)
  return d


class EdgeField(NamedTuple):
  """One edge's height field binned from the point memory, with points per cell."""

  heights: jax.Array  # (G, G) mean relative height per cell (row = region y, col = region x)
  counts: jax.Array  # (G, G) points per cell
  n_points: jax.Array  # () points in the region


def edge_heightfield(points, valid, a, b, ref_z, cfg: EdgeConfig) -> EdgeField:
  """Scatter-mean binning of one edge's region from a point cloud (P, 3) with mask (P,)."""
  g, r = int(cfg.grid), cfg.half_side
  d = region_coords(points[:, :2], a, b, cfg)
  inside = valid & (jnp.abs(d[:, 0]) < r) & (jnp.abs(d[:, 1]) < r)
  ix = jnp.clip(jnp.floor((d[:, 0] + r) / (2 * r) * g), 0, g - 1).astype(jnp.int32)
  iy = jnp.clip(jnp.floor((d[:, 1] + r) / (2 * r) * g), 0, g - 1).astype(jnp.int32)
  seg = jnp.where(inside, iy * g + ix, g * g)  # g*g: a dump segment for outside points
  rel = points[:, 2] - ref_z
  sums = jax.ops.segment_sum(jnp.where(inside, rel, 0.0), seg, num_segments=g * g + 1)[:-1]
  cnt = jax.ops.segment_sum(inside.astype(jnp.float32), seg, num_segments=g * g + 1)[:-1]
  mean = jnp.where(cnt > 0, sums / jnp.maximum(cnt, 1.0), cfg.fill)
  return EdgeField(mean.reshape(g, g), cnt.reshape(g, g), jnp.sum(inside).astype(jnp.int32))


def true_heightfield(hf: HeightField, a, b, ref_z, cfg: EdgeConfig, sub: int = 4) -> jax.Array:
  """The ground truth over one edge's region: the terrain's own surface (MuJoCo's triangulated
  height field ``hf``), averaged over ``sub x sub`` points per cell, relative to ``ref_z``, on
  the same G x G grid and in the same frame as :func:`edge_heightfield` (row = region y, col =
  region x). Every cell is known: no fill, no counts."""
  g, r = int(cfg.grid), cfg.half_side
  step = 2 * r / g
  # sub-sample offsets of the cells, in the region frame: centres of a sub x sub grid per cell
  u = -r + step * (jnp.arange(g * sub, dtype=jnp.float32) + 0.5) / sub
  ux, uy = jnp.meshgrid(u, u)  # (g*sub, g*sub): x along columns, y along rows
  d = jnp.stack([ux.ravel(), uy.ravel()], axis=1)
  if cfg.frame == "edge":  # the inverse of region_coords' rotation
    e = b - a
    th = jnp.arctan2(e[1], e[0])
    c, s = jnp.cos(th), jnp.sin(th)
    d = jnp.stack([c * d[:, 0] - s * d[:, 1], s * d[:, 0] + c * d[:, 1]], axis=1)
  xy = 0.5 * (a + b) + d
  z = jax.vmap(lambda x, y: height_at(hf, x, y))(xy[:, 0], xy[:, 1]) - ref_z
  return z.reshape(g, sub, g, sub).mean(axis=(1, 3))


def segment_distance(p, a, b):
  """Distance from points p (S, 2) to the segment a-b."""
  ab = b - a
  t = jnp.clip(jnp.sum((p - a) * ab, -1) / jnp.maximum(jnp.sum(ab * ab), 1e-12), 0.0, 1.0)
  return jnp.linalg.norm(a + t[:, None] * ab - p, axis=-1)


class EdgeCost(NamedTuple):
  """One edge's traversal cost from its corridor's samples, and its label."""

  cost: jax.Array  # () mean sample cost in the corridor after the plan time
  n_samples: jax.Array  # () samples counted
  keep: jax.Array  # () bool: n_samples >= min_samples
  label: jax.Array  # () 1.0 if cost > 0 (the rollout failed on this edge), else 0.0


def _corridor(sample_xy, sample_time, sample_valid, a, b, t_plan, cfg: EdgeConfig):
  """(S,) bool: the samples that count for edge a-b: valid, within the corridor, after t_plan."""
  near = segment_distance(sample_xy, a, b) <= cfg.corridor_width
  return sample_valid & near & (sample_time > t_plan)


def edge_traversal_cost(
    sample_xy, sample_cost, sample_time, sample_valid, a, b, t_plan, cfg: EdgeConfig
) -> EdgeCost:
  use = _corridor(sample_xy, sample_time, sample_valid, a, b, t_plan, cfg)
  n = jnp.sum(use).astype(jnp.int32)
  cost = jnp.sum(jnp.where(use, sample_cost, 0.0)) / jnp.maximum(n, 1)
  return EdgeCost(cost, n, n >= cfg.min_samples, (cost > 0).astype(jnp.float32))


class EdgeEffort(NamedTuple):
  """One edge's mechanical energy per metre and mean speed-tracking error from its corridor's samples."""

  energy_per_m: jax.Array  # () the samples' energy in the corridor / the edge's length, J/m
  tracking: jax.Array  # () mean of the samples' speed-tracking errors in the corridor, m/s


def edge_effort(
    sample_xy,
    sample_energy,
    sample_tracking,
    sample_time,
    sample_valid,
    a,
    b,
    t_plan,
    cfg: EdgeConfig,
) -> EdgeEffort:
  """The effort the robot spent on edge a-b, over the same samples as
  :func:`edge_traversal_cost`: the energy of those sample periods per metre of edge (time
  spent stalling on the edge counts), and their mean speed-tracking error (0 without samples)."""
  use = _corridor(sample_xy, sample_time, sample_valid, a, b, t_plan, cfg)
  n = jnp.maximum(jnp.sum(use), 1)
  length = jnp.maximum(jnp.linalg.norm(b - a), 1e-6)
  return EdgeEffort(
      jnp.sum(jnp.where(use, sample_energy, 0.0)) / length,
      jnp.sum(jnp.where(use, sample_tracking, 0.0)) / n,
  )
