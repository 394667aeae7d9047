"""Every edge's height field at once: one pass over the point memory per replan.

:func:`superedge_jax.perception.edges.edge_heightfield` bins the whole memory for one edge;
a planner that judges many edges per replan pays that once per edge. Here the graph's edges
are indexed once by a coarse grid of the terrain (``EdgeBins``: for each grid cell, the edges
whose region can hold a point of that cell), so that each point visits only the few edges
around it, and one segment sum gives every edge's cell sums and counts. The fields are those
of ``edge_heightfield`` (the same points in the same cells; only the order of the float sums
differs).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from superedge_jax.perception import edges as perception_edges
from superedge_jax.planning.graph import Graph


class EdgeBins(NamedTuple):
  """A coarse grid over the edges' regions: ``cell_edges[c]`` the edges (padded with E) whose
  region may hold a point of grid cell ``c``."""

  cell_edges: np.ndarray  # (C, M) int32 (NumPy: a constant of the programs that use it)
  origin: np.ndarray  # (2,) lower corner of the grid, m
  cell: float  # grid cell side, m
  shape: tuple  # (nx, ny) cells


def build_edge_bins(graph: Graph, cfg: perception_edges.EdgeConfig, cell: float = 0.25) -> EdgeBins:
  """The index of a concrete graph (NumPy, once per graph and edge config)."""
  try:
    nodes, edges = np.asarray(graph.nodes, np.float64), np.asarray(graph.edges)
  except jax.errors.TracerArrayConversionError:
    raise ValueError(
        "build_edge_bins needs a concrete graph (not one traced under jit): build the index "
        "outside the jitted function"
    ) from None
  if not cell > 0:
    raise ValueError(f"build_edge_bins: cell must be > 0, got {cell}")
  mid = 0.5 * (nodes[edges[:, 0]] + nodes[edges[:, 1]])
  # a point of a region lies within `reach` of its midpoint on each axis (a rotated region: its circle)
  reach = cfg.half_side * (math.sqrt(2.0) if cfg.frame == "edge" else 1.0)
  origin = mid.min(0) - reach
  shape = tuple(int(v) for v in np.maximum(np.ceil((mid.max(0) + reach - origin) / cell), 1))
  cx = origin[0] + (np.arange(shape[0]) + 0.5) * cell
  cy = origin[1] + (np.arange(shape[1]) + 0.5) * cell
  centres = np.stack(np.meshgrid(cx, cy, indexing="ij"), -1).reshape(
      -1, 2
  )  # cell (ix, iy) -> ix * ny + iy
  near = np.all(
      np.abs(centres[:, None, :] - mid[None, :, :]) <= reach + 0.5 * cell + 1e-6, axis=-1
  )  # (C, E)
  m = max(int(near.sum(1).max()), 1)
  order = np.argsort(~near, axis=1, kind="stable")[:, :m]
  table = np.where(np.take_along_axis(near, order, 1), order, edges.shape[0]).astype(np.int32)
  return EdgeBins(table, origin.astype(np.float32), float(cell), shape)


def oriented_edges(graph: Graph, robot_xy):
  """(a, b) of every edge, (E, 2) each, oriented away from the robot (as the planner judges them)."""
  a0, b0 = graph.nodes[graph.edges[:, 0]], graph.nodes[graph.edges[:, 1]]
  swap = (jnp.sum((b0 - robot_xy) ** 2, -1) < jnp.sum((a0 - robot_xy) ** 2, -1))[:, None]
  return jnp.where(swap, b0, a0), jnp.where(swap, a0, b0)


def all_edge_fields(
    bins: EdgeBins,
    graph: Graph,
    points,
    valid,
    robot_xy,
    ref_z,
    cfg: perception_edges.EdgeConfig,
    point_chunk: int = 2048,
    oriented=None,
) -> perception_edges.EdgeField:
  """Every edge's field from one robot's memory (P, 3) / (P,): heights and counts (E, G, G),
  n_points (E,), as ``edge_heightfield`` of each edge oriented by :func:`oriented_edges`.
  The points go through in chunks of ``point_chunk`` (the memory they take is a chunk's).
  ``oriented``: the edges' ``(a, b)`` as :func:`oriented_edges` gives them, where the caller
  has them already."""
  g, n_e = int(cfg.grid), graph.edges.shape[0]
  a, b = oriented_edges(graph, robot_xy) if oriented is None else oriented
  a, b = jnp.concatenate([a, a[:1]]), jnp.concatenate([b, b[:1]])  # row E: the padding's stand-in
  n = -(-points.shape[0] // point_chunk) * point_chunk
  pts = (
      jnp.zeros((n, 3), points.dtype).at[: points.shape[0]].set(points).reshape(-1, point_chunk, 3)
  )
  ok = jnp.zeros((n,), bool).at[: points.shape[0]].set(valid).reshape(-1, point_chunk)

  frames = edge_frames(a, b)

  def add(acc, chunk):
    seg, rel = _segments(bins, frames, n_e, chunk[0], chunk[1], ref_z, cfg)
    sums = jax.ops.segment_sum(rel, seg, num_segments=n_e * g * g + 1)
    cnt = jax.ops.segment_sum(
        (seg < n_e * g * g).astype(jnp.float32), seg, num_segments=n_e * g * g + 1
    )
    return (acc[0] + sums, acc[1] + cnt), None

  zero = jnp.zeros((n_e * g * g + 1,), jnp.float32)
  (sums, cnt), _ = jax.lax.scan(add, (zero, zero), (pts, ok))
  sums, cnt = sums[:-1], cnt[:-1]
  mean = jnp.where(cnt > 0, sums / jnp.maximum(cnt, 1.0), cfg.fill)
  n_points = jnp.sum(cnt.reshape(n_e, -1), axis=1).astype(jnp.int32)
  return perception_edges.EdgeField(mean.reshape(n_e, g, g), cnt.reshape(n_e, g, g), n_points)


def edge_frames(a, b):
  """Each edge's region frame as ``perception.edges.region_coords`` computes it: the
  midpoint (E, 2) and the heading's cosine and sine (E,)."""
  e = b - a
  th = jnp.arctan2(e[:, 1], e[:, 0])
  return 0.5 * (a + b), jnp.cos(th), jnp.sin(th)


def _segments(bins, frames, n_e, points, valid, ref_z, cfg):
  """Each point's cell in each candidate edge's field ((P * M,) segment ids, E * G * G where
  it is outside), and its height relative to ``ref_z`` (0 outside); ``frames``: the edges'
  :func:`edge_frames`, a padding row E last."""
  g, r = int(cfg.grid), cfg.half_side
  q = jnp.floor((points[:, :2] - bins.origin) / bins.cell).astype(jnp.int32)
  in_grid = (
      valid
      & (q[:, 0] >= 0)
      & (q[:, 0] < bins.shape[0])
      & (q[:, 1] >= 0)
      & (q[:, 1] < bins.shape[1])
  )
  cell = jnp.where(in_grid, q[:, 0] * bins.shape[1] + q[:, 1], 0)
  cand = jnp.where(in_grid[:, None], jnp.asarray(bins.cell_edges)[cell], n_e)  # (P, M)

  # each point in each candidate edge's region frame, (P, M): region_coords' arithmetic, its
  # per-edge part (midpoint, heading) gathered from `frames` instead of recomputed per point
  mid, cos_t, sin_t = (x[cand] for x in frames)
  dx, dy = points[:, None, 0] - mid[..., 0], points[:, None, 1] - mid[..., 1]
  if cfg.frame == "edge":
    dx, dy = cos_t * dx + sin_t * dy, -sin_t * dx + cos_t * dy
  inside = (cand < n_e) & (jnp.abs(dx) < r) & (jnp.abs(dy) < r)
  ix = jnp.clip(jnp.floor((dx + r) / (2 * r) * g), 0, g - 1).astype(jnp.int32)
  iy = jnp.clip(jnp.floor((dy + r) / (2 * r) * g), 0, g - 1).astype(jnp.int32)
  seg = jnp.where(inside, cand * (g * g) + iy * g + ix, n_e * g * g).ravel()
  rel = jnp.where(inside, (points[:, 2] - ref_z)[:, None], 0.0).ravel()
  return seg, rel
