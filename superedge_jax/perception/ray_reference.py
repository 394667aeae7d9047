"""The reference ray casters: the same hits as ``lidar.cast_rays`` by other schedules, kept to
check the collection's caster (``lidar.cast_rays_pooled``) against and to compare their speed
(``benchmarks/bench_lidar.py``): ``cast_rays_compact`` (every ray a few steps, then the slow
ones gathered and run on), its ``tiered`` levels (gathered in shrinking batches), and
``cast_ray_columns`` (a fixed amount of work per ray)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from superedge_jax.perception.lidar import (
    _BIG,
    HitBounds,
    _cell_t,
    _check_levels,
    _compacted,
    _entry,
    _finish,
)
from superedge_jax.sim.terrain.heightfield import HeightField


def cast_rays_by(method, hf, bounds, origins, directions, min_range, max_range, skip_blocks):
  """``lidar.cast_rays`` with a reference ``method`` ("compact", "tiered" or "columns")."""
  if method == "compact":
    return cast_rays_compact(hf, bounds, origins, directions, min_range, max_range, skip_blocks)
  if method == "tiered":
    levels = tiered_levels(directions.shape[0])
    return cast_rays_compact(
        hf, bounds, origins, directions, min_range, max_range, skip_blocks, levels=levels
    )
  one = lambda o, v: cast_ray_columns(hf, bounds, o, v, min_range, max_range)
  return jax.vmap(one)(origins, directions)


def cast_rays_compact(
    hf: HeightField,
    bounds: HitBounds,
    origins,
    directions,
    min_range=0.0,
    max_range=100.0,
    skip_blocks: bool = True,
    first_iters: int = 16,
    batch: int = 0,
    levels=None,
):
  """:func:`cast_ray` for many rays, compacting the slow ones. Under ``vmap`` a traversal
  loop runs as long as its longest ray, and most rays end (hit, or leave the field or the
  range) in a few iterations. So every ray first makes at most ``first_iters`` iterations;
  the rays still going are then gathered, ``batch`` at a time (default: an eighth of the
  rays), and each batch traverses to the end. Every ray makes exactly the iterations it
  would alone, so the result equals :func:`cast_ray`'s; the batches repeat until no ray is
  left, however many there are.

  ``levels``: instead of one gathering level, a sequence of ``(batch, cap)`` levels; level
  j gathers the rays still going with fewer than ``cap`` iterations, ``batch`` at a time,
  and runs each batch up to ``cap`` iterations in all; the last level's cap is ``None``
  (to the end). Smaller batches for the rarer, longer rays keep the lanes that wait on the
  longest ray few (see :func:`tiered_levels`)."""
  n = directions.shape[0]
  levels = _check_levels(n, first_iters, batch, levels)
  return _compacted(
      lambda e: (hf, bounds),
      jnp.zeros((n,), jnp.int32),
      origins,
      directions,
      min_range,
      max_range,
      skip_blocks,
      first_iters,
      levels,
  )


def tiered_levels(n: int, first_iters: int = 16):
  """The ``"tiered"`` caster's levels for ``n`` rays: a quarter of the rays up to 3 x
  ``first_iters`` iterations, a sixteenth up to 7 x, a sixty-fourth to the end (on 8 train
  fields, 0-23% of a scan's rays outlived 16 iterations, 0-5% 48 and 0-2% 100)."""
  q = lambda d: max(1, -(-n // d))
  return ((q(4), 3 * first_iters), (q(16), 7 * first_iters), (q(64), None))


def column_count(hf: HeightField, max_range: float) -> int:
  """Static bound on the grid columns (along the ray's major axis) a ray of ``max_range``
  crosses: its major-axis extent is at most max_range / cell cells, plus the two partial ends."""
  return int(min(np.ceil(max_range / hf.cell) + 2, max(hf.shape) - 1))


def cast_ray_columns(
    hf: HeightField,
    bounds: HitBounds,
    origin,
    direction,
    min_range=0.0,
    max_range=100.0,
    chunk: int = 8,
):
  """Same result as :func:`cast_ray`, without a data-dependent loop: the cells a ray crosses
  are enumerated in closed form. Along its major axis (x or y, whichever its direction has
  more of) the ray crosses at most ``column_count`` columns of cells, and inside one column
  it spans at most two cells of the minor axis (the ones at its entry and exit). Both cells'
  triangles are tested for every column, a fixed ``4 * column_count`` ray/triangle tests per
  ray in a ``lax.scan`` over ``chunk`` columns at a time; the nearest hit in range wins.
  Every tested triangle is part of the surface and every crossed cell is tested, so this is
  exact. Under ``vmap`` every ray does the same work (no ray waits for the longest one)."""
  o, v, t_in, t_start, t_end, wall_hit = _entry(hf, bounds, origin, direction, min_range, max_range)
  (sx, sy), cell, (nrow, ncol) = hf.size, hf.cell, hf.shape
  n_col = column_count(hf, max_range)
  n_chunks = -(-n_col // chunk)
  # grid coordinates (column, row) of the ray: g(t) = g0 + t * dg
  g0 = jnp.stack([(o[0] + sx) / cell, (o[1] + sy) / cell])
  dg = v[:2] / cell
  major_x = jnp.abs(dg[0]) >= jnp.abs(dg[1])
  a0, da = jnp.where(major_x, g0[0], g0[1]), jnp.where(major_x, dg[0], dg[1])
  m0, dm = jnp.where(major_x, g0[1], g0[0]), jnp.where(major_x, dg[1], dg[0])
  n_major = jnp.where(major_x, ncol, nrow) - 1  # cells along the major axis
  n_minor = jnp.where(major_x, nrow, ncol) - 1
  moving = jnp.abs(da) > 1e-9  # else a vertical ray: one cell, the start cell
  step = jnp.where(da >= 0, 1, -1).astype(jnp.int32)
  j0 = jnp.floor(a0 + t_start * da).astype(jnp.int32)
  safe_da = jnp.where(moving, da, 1.0)

  def cell_hit(j, m):
    c = jnp.clip(jnp.where(major_x, j, m), 0, ncol - 2)
    r = jnp.clip(jnp.where(major_x, m, j), 0, nrow - 2)
    t = _cell_t(hf, o, v, r, c, t_start)
    return jnp.where(t <= t_end, t, _BIG)

  def column(k):
    j = j0 + step * k
    # the part of [t_start, t_end] inside column j (major coordinate in [j, j + 1])
    ta, tb = (j - a0) / safe_da, (j + 1 - a0) / safe_da
    lo = jnp.where(moving, jnp.maximum(jnp.minimum(ta, tb), t_start), t_start)
    hi = jnp.where(moving, jnp.minimum(jnp.maximum(ta, tb), t_end), t_end)
    used = (lo <= hi) & (j >= 0) & (j < n_major) & (moving | (k == 0))
    m_lo = jnp.floor(m0 + lo * dm).astype(jnp.int32)
    m_hi = jnp.floor(m0 + hi * dm).astype(jnp.int32)
    t = jnp.minimum(
        jnp.where((m_lo >= 0) & (m_lo < n_minor), cell_hit(j, m_lo), _BIG),
        jnp.where((m_hi >= 0) & (m_hi < n_minor), cell_hit(j, m_hi), _BIG),
    )
    return jnp.where(used, t, _BIG)

  def body(best, ks):
    return jnp.minimum(best, jnp.min(jax.vmap(column)(ks))), None

  ks = jnp.arange(n_chunks * chunk, dtype=jnp.int32).reshape(n_chunks, chunk)
  best = jax.lax.scan(body, jnp.float32(_BIG), ks)[0]
  return _finish(best, t_in, t_start, t_end, wall_hit, min_range, max_range)
