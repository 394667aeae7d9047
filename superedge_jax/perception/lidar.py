"""Exact lidar ray casting against a HeightField, and a spinning VLP-16 style scan.

The surface is MuJoCo's height-field geometry: every grid cell split into two triangles
along its ``(r, c)``-``(r + 1, c + 1)`` diagonal, plus the field's four side walls down to
its floor. ``cast_ray`` walks the cells the ray's (x, y) projection crosses, in order
(Amanatides-Woo grid traversal), and tests the two triangles of each: the first cell with
a hit holds the nearest hit, so nothing is skipped however thin a feature is. It is
written for one ray; ``cast_rays`` vmaps it over rays (and ``jax.vmap`` over envs).

Misses return ``MISS`` (-1.0) as the distance. Only hits with distance in
``[min_range, max_range]`` count: anything nearer or farther is a miss.

The robot's own body does not block rays: the caster sees only the terrain (the real
sensor's self-returns are filtered by a body mask, which this models exactly).
"""

from __future__ import annotations

import dataclasses
import functools
from typing import NamedTuple, Optional

import jax
import jax.numpy as jnp
import numpy as np

from superedge_jax.sim.rotations import quat_to_mat
from superedge_jax.sim.terrain.heightfield import HeightField

MISS = -1.0
_BIG = 1e30


BLOCK = 8  # cells per side of a block in the max-height map used to skip empty space


class HitBounds(NamedTuple):
  """Per-terrain data computed once and shared by all rays: the field's z extent (padded by
  1 mm, the box the traversal searches), the highest vertex of every ``BLOCK x BLOCK`` block
  of cells, and the exact bottom of the side walls."""

  z_floor: jax.Array
  z_top: jax.Array
  block_max: jax.Array  # (ceil((nrow-1)/B), ceil((ncol-1)/B))
  z_wall_bottom: jax.Array  # the side walls span [z_wall_bottom, border profile], as MuJoCo's


def hit_bounds(hf: HeightField, floor: Optional[float] = None) -> HitBounds:
  """``floor``: bottom of the side walls (MuJoCo: geom z - base depth); default min height."""
  top = jnp.max(hf.data)
  bottom = (
      jnp.min(hf.data)
      if floor is None
      else jnp.minimum(jnp.asarray(floor, jnp.float32), jnp.min(hf.data))
  )
  nrow, ncol = hf.shape
  nbr, nbc = -(-(nrow - 1) // BLOCK), -(-(ncol - 1) // BLOCK)
  # block (i, j) covers cells [i*B, i*B + B - 1], i.e. vertices [i*B, i*B + B]
  pad = jnp.pad(hf.data, ((0, nbr * BLOCK + 1 - nrow), (0, nbc * BLOCK + 1 - ncol)), mode="edge")
  bm = jax.lax.reduce_window(
      pad, -jnp.inf, jax.lax.max, (BLOCK + 1, BLOCK + 1), (BLOCK, BLOCK), "VALID"
  )
  # pad the box so that a surface lying exactly on its top (flat ground) is not missed; the
  # side walls still end at the exact floor (a ray 0.5 mm below it passes under them)
  return HitBounds(bottom - 1e-3, top + 1e-3, bm, bottom)


def _tri(o, v, a, b, c):
  """Moller-Trumbore ray/triangle distance (double-sided); _BIG when missed."""
  e1, e2 = b - a, c - a
  p = jnp.cross(v, e2)
  det = jnp.dot(e1, p)
  ok = jnp.abs(det) > 1e-12
  inv = jnp.where(ok, 1.0 / jnp.where(ok, det, 1.0), 0.0)
  s = o - a
  u = jnp.dot(s, p) * inv
  q = jnp.cross(s, e1)
  w = jnp.dot(v, q) * inv
  t = jnp.dot(e2, q) * inv
  eps = 1e-6
  hit = ok & (u >= -eps) & (w >= -eps) & (u + w <= 1 + eps)
  return jnp.where(hit, t, _BIG)


def _slab(o, v, lo, hi):
  """Entry/exit distances of a ray through an axis-aligned box, and the entry axis."""
  safe = jnp.where(jnp.abs(v) > 1e-12, v, 1e-12)
  t1, t2 = (lo - o) / safe, (hi - o) / safe
  tmin, tmax = jnp.minimum(t1, t2), jnp.maximum(t1, t2)
  # axes the ray is parallel to: inside the slab -> unbounded, outside -> empty
  par = jnp.abs(v) <= 1e-12
  inside = (o >= lo) & (o <= hi)
  tmin = jnp.where(par, jnp.where(inside, -_BIG, _BIG), tmin)
  tmax = jnp.where(par, jnp.where(inside, _BIG, -_BIG), tmax)
  return jnp.max(tmin), jnp.min(tmax), jnp.argmax(tmin)


def _entry(hf: HeightField, bounds: HitBounds, origin, direction, min_range, max_range):
  """(o, v) as float32, the ray's entry distance into the field's box, the [start, end]
  distances to search, and whether it enters through a side wall below the border profile."""
  o = jnp.asarray(origin, jnp.float32)
  v = jnp.asarray(direction, jnp.float32)
  sx, sy = hf.size
  cell = hf.cell
  nrow, ncol = hf.shape
  data = hf.data
  lo = jnp.stack([jnp.float32(-sx), jnp.float32(-sy), bounds.z_floor])
  hi = jnp.stack([jnp.float32(sx), jnp.float32(sy), bounds.z_top])
  t_in, t_out, axis = _slab(o, v, lo, hi)
  t_start = jnp.maximum(t_in, min_range)
  t_end = jnp.minimum(t_out, max_range)

  # Side walls: a ray that enters through a side face below the border profile hits the wall.
  pe = o + t_in * v
  on_x_wall = axis == 0
  on_y_wall = axis == 1
  # border profile along the wall (linear between border vertices = triangle edges)
  fc = jnp.clip((pe[0] + sx) / cell, 0.0, ncol - 1.0)
  fr = jnp.clip((pe[1] + sy) / cell, 0.0, nrow - 1.0)
  col_w = jnp.where(pe[0] > 0, ncol - 1, 0)
  row_w = jnp.where(pe[1] > 0, nrow - 1, 0)
  r0 = jnp.clip(jnp.floor(fr), 0, nrow - 2).astype(jnp.int32)
  c0 = jnp.clip(jnp.floor(fc), 0, ncol - 2).astype(jnp.int32)
  hx = data[r0, col_w] + (fr - r0) * (data[r0 + 1, col_w] - data[r0, col_w])
  hy = data[row_w, c0] + (fc - c0) * (data[row_w, c0 + 1] - data[row_w, c0])
  h_wall = jnp.where(on_x_wall, hx, hy)
  wall_hit = (
      (on_x_wall | on_y_wall)
      & (t_in >= 0)
      & (pe[2] <= h_wall)
      & (pe[2] >= bounds.z_wall_bottom)
      & (t_in <= t_out)
  )
  # The bottom face: a ray rising from below the floor meets it first where it lies inside the
  # field's (x, y) extent (MuJoCo's height field is a closed solid).
  zb = bounds.z_wall_bottom
  t_b = (zb - o[2]) / jnp.where(v[2] > 1e-12, v[2], 1.0)
  pb = o + t_b * v
  bottom_hit = (
      (v[2] > 1e-12) & (o[2] < zb) & (jnp.abs(pb[0]) <= sx) & (jnp.abs(pb[1]) <= sy) & ~wall_hit
  )
  t_in = jnp.where(bottom_hit, t_b, t_in)
  return o, v, t_in, t_start, t_end, wall_hit | bottom_hit


def _cell_t(hf: HeightField, o, v, r, c, t_start):
  """Nearest distance >= t_start at which the ray meets cell (r, c)'s two triangles (_BIG if none)."""
  (sx, sy), cell, data = hf.size, hf.cell, hf.data

  def vert(rr, cc):
    return jnp.stack([-sx + cc * cell, -sy + rr * cell, data[rr, cc]])

  a, b = vert(r, c), vert(r + 1, c + 1)
  t1 = _tri(o, v, a, vert(r, c + 1), b)
  t2 = _tri(o, v, a, b, vert(r + 1, c))
  return jnp.minimum(jnp.where(t1 >= t_start, t1, _BIG), jnp.where(t2 >= t_start, t2, _BIG))


def _finish(best, t_in, t_start, t_end, wall_hit, min_range, max_range):
  best = jnp.where(wall_hit & (t_in >= min_range) & (t_in <= max_range), t_in, best)
  best = jnp.where((t_start > t_end) & ~wall_hit, _BIG, best)
  return jnp.where(best < _BIG, best, MISS)


class _Ray(NamedTuple):
  """Per-ray constants of the grid traversal."""

  o: jax.Array
  v: jax.Array
  t_in: jax.Array
  t_start: jax.Array
  t_end: jax.Array
  wall_hit: jax.Array
  step_c: jax.Array
  step_r: jax.Array
  inv_x: jax.Array
  inv_y: jax.Array
  dtx: jax.Array
  dty: jax.Array


class _Walk(NamedTuple):
  """Per-ray state of the grid traversal: current cell, entry distance into it, distances to
  the next x / y cell boundary, nearest hit so far, iterations done."""

  r: jax.Array
  c: jax.Array
  t_lo: jax.Array
  tmx: jax.Array
  tmy: jax.Array
  best: jax.Array
  i: jax.Array


def _next_t(hf: HeightField, idx, step, o_ax, inv, half):
  b = -half + (idx + jnp.where(step > 0, 1, 0)) * hf.cell
  return jnp.where(jnp.abs(inv) < _BIG, (b - o_ax) * inv, _BIG)


def _walk_start(hf: HeightField, bounds: HitBounds, origin, direction, min_range, max_range):
  """The traversal's constants and its state at the ray's start point, for one ray."""
  o, v, t_in, t_start, t_end, wall_hit = _entry(hf, bounds, origin, direction, min_range, max_range)
  (sx, sy), cell, (nrow, ncol) = hf.size, hf.cell, hf.shape
  p0 = o + t_start * v
  c = jnp.clip(jnp.floor((p0[0] + sx) / cell), 0, ncol - 2).astype(jnp.int32)
  r = jnp.clip(jnp.floor((p0[1] + sy) / cell), 0, nrow - 2).astype(jnp.int32)
  step_c = jnp.where(v[0] > 0, 1, -1).astype(jnp.int32)
  step_r = jnp.where(v[1] > 0, 1, -1).astype(jnp.int32)
  inv_x = jnp.where(jnp.abs(v[0]) > 1e-12, 1.0 / jnp.where(jnp.abs(v[0]) > 1e-12, v[0], 1.0), _BIG)
  inv_y = jnp.where(jnp.abs(v[1]) > 1e-12, 1.0 / jnp.where(jnp.abs(v[1]) > 1e-12, v[1], 1.0), _BIG)
  dtx = jnp.where(jnp.abs(inv_x) < _BIG, cell * jnp.abs(inv_x), _BIG)
  dty = jnp.where(jnp.abs(inv_y) < _BIG, cell * jnp.abs(inv_y), _BIG)
  ray = _Ray(o, v, t_in, t_start, t_end, wall_hit, step_c, step_r, inv_x, inv_y, dtx, dty)
  walk = _Walk(
      r,
      c,
      t_start,
      _next_t(hf, c, step_c, o[0], inv_x, sx),
      _next_t(hf, r, step_r, o[1], inv_y, sy),
      jnp.float32(_BIG),
      jnp.int32(0),
  )
  return ray, walk


def _max_iters(hf: HeightField) -> int:
  return hf.shape[0] + hf.shape[1] + 2


def _walk_live(hf: HeightField, ray: _Ray, w: _Walk):
  """Whether the traversal of a ray still has cells to visit (no hit yet, inside the field
  and its search interval, under the iteration bound)."""
  nrow, ncol = hf.shape
  return (
      (w.best >= _BIG)
      & (w.t_lo <= ray.t_end)
      & (w.r >= 0)
      & (w.r <= nrow - 2)
      & (w.c >= 0)
      & (w.c <= ncol - 2)
      & (w.i < _max_iters(hf))
  )


def _walk_step(hf: HeightField, bounds: HitBounds, ray: _Ray, w: _Walk, skip_blocks: bool) -> _Walk:
  """One iteration: skip the current block if the ray passes above it, else test the
  current cell's triangles and step to the next cell."""
  (sx, sy), cell, (nrow, ncol) = hf.size, hf.cell, hf.shape
  o, inv_x, inv_y, step_c, step_r = ray.o, ray.inv_x, ray.inv_y, ray.step_c, ray.step_r
  v = ray.v
  r, c = w.r, w.c
  nb_r, nb_c = bounds.block_max.shape
  # Block skip: if the ray stays above the block's highest vertex until it leaves the
  # block, jump to the first cell of the next block instead of visiting each cell.
  br, bc = r // BLOCK, c // BLOCK
  bx = -sx + jnp.minimum((bc + jnp.where(step_c > 0, 1, 0)) * BLOCK, ncol - 1) * cell
  by = -sy + jnp.minimum((br + jnp.where(step_r > 0, 1, 0)) * BLOCK, nrow - 1) * cell
  tbx = jnp.where(jnp.abs(inv_x) < _BIG, (bx - o[0]) * inv_x, _BIG)
  tby = jnp.where(jnp.abs(inv_y) < _BIG, (by - o[1]) * inv_y, _BIG)
  t_bexit = jnp.minimum(tbx, tby)
  t_b1 = jnp.minimum(t_bexit, ray.t_end)
  z_low = jnp.minimum(o[2] + w.t_lo * v[2], o[2] + t_b1 * v[2])
  skip = skip_blocks & (
      z_low > bounds.block_max[jnp.clip(br, 0, nb_r - 1), jnp.clip(bc, 0, nb_c - 1)] + 1e-5
  )
  exit_x = tbx < tby
  p_exit = o + t_bexit * v
  c_s = jnp.where(
      exit_x,
      jnp.where(step_c > 0, (bc + 1) * BLOCK, bc * BLOCK - 1),
      jnp.clip(jnp.floor((p_exit[0] + sx) / cell), bc * BLOCK, bc * BLOCK + BLOCK - 1),
  ).astype(jnp.int32)
  r_s = jnp.where(
      exit_x,
      jnp.clip(jnp.floor((p_exit[1] + sy) / cell), br * BLOCK, br * BLOCK + BLOCK - 1),
      jnp.where(step_r > 0, (br + 1) * BLOCK, br * BLOCK - 1),
  ).astype(jnp.int32)
  tmx_s = _next_t(hf, c_s, step_c, o[0], inv_x, sx)
  tmy_s = _next_t(hf, r_s, step_r, o[1], inv_y, sy)
  # Otherwise: test this cell's two triangles and step to the next cell.
  t = _cell_t(hf, o, v, r, c, ray.t_start)
  t = jnp.where((t <= ray.t_end) & ~skip, t, _BIG)
  go_x = w.tmx < w.tmy
  r_n = jnp.where(go_x, r, r + step_r)
  c_n = jnp.where(go_x, c + step_c, c)
  tlo_n = jnp.minimum(w.tmx, w.tmy)
  tmx_n = jnp.where(go_x, w.tmx + ray.dtx, w.tmx)
  tmy_n = jnp.where(go_x, w.tmy, w.tmy + ray.dty)
  return _Walk(
      jnp.where(skip, r_s, r_n),
      jnp.where(skip, c_s, c_n),
      jnp.where(skip, t_bexit, tlo_n),
      jnp.where(skip, tmx_s, tmx_n),
      jnp.where(skip, tmy_s, tmy_n),
      t,
      w.i + 1,
  )


def _walk(
    hf: HeightField, bounds: HitBounds, ray: _Ray, w: _Walk, skip_blocks: bool, max_iters=None
) -> _Walk:
  """Run the traversal of one ray until it is done (or has made ``max_iters`` iterations)."""
  cap = _max_iters(hf) if max_iters is None else max_iters
  return jax.lax.while_loop(
      lambda s: _walk_live(hf, ray, s) & (s.i < cap),
      lambda s: _walk_step(hf, bounds, ray, s, skip_blocks),
      w,
  )


def _walk_finish(ray: _Ray, w: _Walk, min_range, max_range):
  return _finish(w.best, ray.t_in, ray.t_start, ray.t_end, ray.wall_hit, min_range, max_range)


def cast_ray(
    hf: HeightField,
    bounds: HitBounds,
    origin,
    direction,
    min_range=0.0,
    max_range=100.0,
    skip_blocks: bool = True,
):
  """Distance along unit ``direction`` from ``origin`` (world frame) to the terrain, or MISS.

  ``skip_blocks``: jump over ``BLOCK x BLOCK`` blocks the ray passes above (same result,
  fewer loop iterations for rays over low ground)."""
  ray, w = _walk_start(hf, bounds, origin, direction, min_range, max_range)
  return _walk_finish(ray, _walk(hf, bounds, ray, w, skip_blocks), min_range, max_range)


def _check_levels(n, first_iters, batch, levels):
  if levels is None:
    levels = ((int(batch) if batch else max(1, -(-n // 8)), None),)
  levels = tuple((int(b), None if c is None else int(c)) for b, c in levels)
  if first_iters < 0 or not levels or any(b < 1 for b, _ in levels) or levels[-1][1] is not None:
    raise ValueError(
        f"compact lidar needs first_iters >= 0, every level's batch >= 1 and a last level "
        f"without a cap; got first_iters={first_iters}, batch={batch}, levels={levels}"
    )
  caps = [first_iters] + [c for _, c in levels[:-1]]
  if any(b <= a for a, b in zip(caps, caps[1:])):
    raise ValueError(
        f"compact lidar level caps must grow past first_iters={first_iters}, got levels={levels}"
    )
  return levels


def _compacted(
    view, env, origins, directions, min_range, max_range, skip_blocks, first_iters, levels
):
  """The compacted traversal of rays ``(N, 3)``; ray i sees the field ``view(env[i])``, a
  ``(HeightField, HitBounds)`` pair (one field for :func:`cast_rays_compact`, the field of
  the ray's env for :func:`cast_rays_pooled`)."""
  n = directions.shape[0]

  def start(e, o, v):
    h, b = view(e)
    return _walk_start(h, b, o, v, min_range, max_range)

  def walk(cap):
    def one(e, r_, w_):
      h, b = view(e)
      return _walk(h, b, r_, w_, skip_blocks, cap)

    return jax.vmap(one)

  def live(e, r_, w_):
    return _walk_live(view(e)[0], r_, w_)

  ray, w = jax.vmap(start)(env, origins, directions)
  w = walk(first_iters)(env, ray, w)

  for size, cap in levels:
    size = min(size, n)
    pending = jax.vmap(live)(env, ray, w)
    if cap is not None:
      pending = pending & (w.i < cap)

    def one_batch(s, size=size, cap=cap):
      w, pending = s
      idx = jnp.nonzero(pending, size=size, fill_value=n)[0]
      take = jnp.minimum(idx, n - 1)
      sub_w = walk(cap)(
          env[take], jax.tree.map(lambda a: a[take], ray), jax.tree.map(lambda a: a[take], w)
      )
      w = jax.tree.map(lambda a, b: a.at[idx].set(b, mode="drop"), w, sub_w)
      return w, pending.at[idx].set(False, mode="drop")

    w = jax.lax.while_loop(lambda s: jnp.any(s[1]), one_batch, (w, pending))[0]
  return jax.vmap(lambda r_, w_: _walk_finish(r_, w_, min_range, max_range))(ray, w)


class _EnvRows:
  """Indexing view of env ``e``'s slice of a batched array: ``v[i, j]`` is ``a[e, i, j]``
  (one gather, with ``e`` traced per ray), so rays of many envs share one batched field."""

  def __init__(self, a, e):
    self.a, self.e = a, e

  @property
  def shape(self):
    return self.a.shape[1:]

  def __getitem__(self, idx):
    return self.a[(self.e,) + tuple(idx)]


def pooled_levels(n: int):
  """The ``"pooled"`` caster's levels for ``n`` rays in all (every env's): no first pass,
  then half of the rays to 8 iterations, a quarter to 16, a twelfth to 32, a sixty-fourth
  to the end. Over the rays of many envs these fractions are averages (on 64 train fields
  at random poses, 40-45% of the rays were live at the start, 15-17% outlived 8
  iterations, 5-6% 16 and under 1% 32), not the worst env's as in a per-env caster."""
  q = lambda d: max(1, -(-n // d))
  return ((q(2), 8), (q(4), 16), (q(12), 32), (q(64), None))


def cast_rays_pooled(
    hfs: HeightField,
    origins,
    directions,
    min_range=0.0,
    max_range=100.0,
    floor=None,
    skip_blocks: bool = True,
    first_iters: int = 0,
    levels=None,
):
  """:func:`cast_rays` of many envs at once, their rays compacted together: ``hfs`` holds one
  field per env (data ``(E, rows, cols)``), ``origins`` ``(E, 3)`` or ``(E, N, 3)``,
  ``directions`` ``(E, N, 3)``; returns ``(E, N)`` distances, equal to :func:`cast_ray`'s.

  A per-env compacted caster under ``vmap`` gathers each env's slow rays in batches sized
  for that env, and the batch loop runs as often as the worst env needs; here the slow rays
  of all envs are gathered together (``levels``, default :func:`pooled_levels` of the
  ``E * N`` rays), so the batches follow the average env. Each ray reads its own env's
  field and bounds. On several devices the gathers cross the env shards: meant for one."""
  data = jnp.asarray(hfs.data, jnp.float32)
  if data.ndim != 3 or jnp.ndim(directions) != 3 or directions.shape[0] != data.shape[0]:
    raise ValueError(
        f"cast_rays_pooled needs fields (E, rows, cols) and directions (E, N, 3) of one E, got "
        f"{tuple(data.shape)} and {tuple(jnp.shape(directions))}"
    )
  n_env, n = directions.shape[:2]
  b = jax.vmap(lambda d: hit_bounds(HeightField(data=d, size=hfs.size, cell=hfs.cell), floor))(data)
  env = jnp.repeat(jnp.arange(n_env, dtype=jnp.int32), n)
  origins = jnp.broadcast_to(
      jnp.asarray(origins, jnp.float32).reshape(n_env, -1, 3), directions.shape
  )

  def view(e):
    return (
        HeightField(data=_EnvRows(data, e), size=hfs.size, cell=hfs.cell),
        HitBounds(b.z_floor[e], b.z_top[e], _EnvRows(b.block_max, e), b.z_wall_bottom[e]),
    )

  total = n_env * n
  levels = _check_levels(total, first_iters, 0, pooled_levels(total) if levels is None else levels)
  d = _compacted(
      view,
      env,
      origins.reshape(total, 3),
      jnp.asarray(directions, jnp.float32).reshape(total, 3),
      min_range,
      max_range,
      skip_blocks,
      first_iters,
      levels,
  )
  return d.reshape(n_env, n)


METHODS = ("traverse", "columns", "compact", "tiered", "pooled")


def cast_rays(
    hf: HeightField,
    origins,
    directions,
    min_range=0.0,
    max_range=100.0,
    floor=None,
    skip_blocks: bool = True,
    method: str = "traverse",
):
  """Vmapped caster over rays: origins, directions (N, 3) -> distances (N,). ``method``:
  ``"pooled"`` (:func:`cast_rays_pooled`, the collection's; its gathering pays over many envs'
  rays at once, see :func:`scan_batch`), ``"traverse"`` (:func:`cast_ray`, cell by cell with
  early exit), or one of the reference casters of ``perception.ray_reference`` (``"compact"``,
  ``"tiered"``, ``"columns"``); all agree exactly."""
  if method not in METHODS:
    raise ValueError(f"lidar method must be one of {METHODS}, got {method!r}")
  origins = jnp.broadcast_to(jnp.asarray(origins, jnp.float32), jnp.shape(directions))
  directions = jnp.asarray(directions, jnp.float32)
  if method == "pooled":
    one_env = HeightField(data=jnp.asarray(hf.data)[None], size=hf.size, cell=hf.cell)
    return cast_rays_pooled(
        one_env, origins[None], directions[None], min_range, max_range, floor, skip_blocks
    )[0]
  b = hit_bounds(hf, floor)
  if method in ("compact", "tiered", "columns"):  # the reference casters
    from superedge_jax.perception import ray_reference

    return ray_reference.cast_rays_by(
        method, hf, b, origins, directions, min_range, max_range, skip_blocks
    )
  else:
    one = lambda o, v: cast_ray(hf, b, o, v, min_range, max_range, skip_blocks)
  return jax.vmap(one)(origins, directions)


# ---------------------------------------------------------------------------------------
# Scan pattern


@dataclasses.dataclass(frozen=True)
class LidarConfig:
  """A spinning multi-channel lidar (defaults: Velodyne VLP-16 class)."""

  channels: int = 16  # laser channels, spread evenly over the elevation range
  min_elevation_deg: float = -15.0  # lowest channel's elevation, deg (negative: below the horizon)
  max_elevation_deg: float = 15.0  # highest channel's elevation, deg
  azimuth_steps: int = 360  # rays per channel per revolution (360 -> 1 deg)
  rate_hz: float = 10.0  # revolutions per second; one scan = one revolution
  min_range: float = 0.3  # returns nearer than this are dropped, m
  max_range: float = 15.0  # returns farther than this are misses, m
  range_noise: float = 0.0  # std of additive Gaussian range noise, m
  dropout: float = 0.0  # probability that a return is lost
  mount: tuple = (-0.364, 0.0, 0.142)  # lidar optical centre in the base frame (ANYmal C)
  pitch_deg: float = 0.0  # the spin axis tilted forward by this much (> 0: the front rays
  # look down; ANYmal C's lidar sits level, 0)
  method: str = "pooled"  # ray caster: "pooled" (traversal, the rays of all envs of a batch
  # gathered together in shrinking batches, see scan_batch; meant for
  # envs on one device), "tiered" (the same per env: slow rays gathered
  # after a few steps), "compact" (per env, one batch size),
  # "traverse" (cell by cell) or "columns" (fixed work per ray)

  def validate(self):
    if self.channels < 1 or self.azimuth_steps < 1:
      raise ValueError(
          f"lidar channels and azimuth_steps must be >= 1, got {self.channels}, {self.azimuth_steps}"
      )
    if not self.min_elevation_deg <= self.max_elevation_deg:
      raise ValueError(
          f"lidar min_elevation_deg={self.min_elevation_deg} > max_elevation_deg={self.max_elevation_deg}"
      )
    if not 0 <= self.min_range < self.max_range:
      raise ValueError(
          f"lidar needs 0 <= min_range < max_range, got {self.min_range}, {self.max_range}"
      )
    if self.method not in METHODS:
      raise ValueError(f"lidar.method must be one of {METHODS}, got {self.method!r}")
    if not -90.0 < self.pitch_deg < 90.0:
      raise ValueError(f"lidar pitch_deg must be in (-90, 90), got {self.pitch_deg!r}")
    if not 0 <= self.dropout < 1 or self.range_noise < 0 or self.rate_hz <= 0:
      raise ValueError(
          f"lidar dropout must be in [0, 1), range_noise >= 0, rate_hz > 0; got "
          f"{self.dropout}, {self.range_noise}, {self.rate_hz}"
      )
    return self

  @property
  def rays_per_scan(self) -> int:
    return self.channels * self.azimuth_steps


def scan_directions(cfg: LidarConfig) -> np.ndarray:
  """Unit ray directions in the base frame, (channels * azimuth_steps, 3): the sensor's pattern
  pitched forward (about the base y axis) by ``cfg.pitch_deg``."""
  el = np.deg2rad(np.linspace(cfg.min_elevation_deg, cfg.max_elevation_deg, cfg.channels))
  az = 2 * np.pi * np.arange(cfg.azimuth_steps) / cfg.azimuth_steps
  E, A = np.meshgrid(el, az, indexing="ij")
  d = np.stack([np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), np.sin(E)], -1).reshape(-1, 3)
  th = np.deg2rad(cfg.pitch_deg)
  pitch = np.array([[np.cos(th), 0.0, np.sin(th)], [0.0, 1.0, 0.0], [-np.sin(th), 0.0, np.cos(th)]])
  return (d @ pitch.T).astype(np.float32)


class Scan(NamedTuple):
  """One lidar revolution: world-frame points, their validity and measured ranges."""

  points: jax.Array  # (N, 3) world-frame points (undefined where not valid)
  valid: jax.Array  # (N,) bool: a return within range, not dropped
  distance: jax.Array  # (N,) measured range (MISS where no return)


def _pose_rays(base_pos, base_quat, cfg: LidarConfig):
  """The scan's origin (3,) and world-frame ray directions (N, 3) at a base pose."""
  R = quat_to_mat(jnp.asarray(base_quat, jnp.float32))
  origin = jnp.asarray(base_pos, jnp.float32) + R @ jnp.asarray(cfg.mount, jnp.float32)
  return origin, jnp.asarray(scan_directions(cfg)) @ R.T


def _returns(key, origin, dirs, dist, cfg: LidarConfig) -> Scan:
  """Range noise and dropout applied to exact distances, and the returns as points."""
  k_noise, k_drop = jax.random.split(key)
  hit = dist >= 0
  noisy = dist + cfg.range_noise * jax.random.normal(k_noise, dist.shape)
  keep = jax.random.uniform(k_drop, dist.shape) >= cfg.dropout
  valid = hit & keep & (noisy >= cfg.min_range) & (noisy <= cfg.max_range)
  measured = jnp.where(valid, noisy, MISS)
  points = origin + dirs * jnp.where(valid, noisy, 0.0)[:, None]
  return Scan(points, valid, measured)


def scan(
    key,
    hf: HeightField,
    base_pos,
    base_quat,
    cfg: LidarConfig,
    floor=None,
    skip_blocks: bool = True,
) -> Scan:
  """One revolution from the lidar mounted on a base at ``base_pos``/``base_quat`` (w, x, y, z).

  The revolution is taken as instantaneous at the current pose (the base moves a few cm
  during a 0.1 s revolution at walking speed; motion distortion is not modelled).
  """
  origin, dirs = _pose_rays(base_pos, base_quat, cfg)
  dist = cast_rays(hf, origin, dirs, cfg.min_range, cfg.max_range, floor, skip_blocks, cfg.method)
  return _returns(key, origin, dirs, dist, cfg)


# jitted at module level with the configuration static: a program traced after another of the
# same shapes in one process reuses this traced cast (as with sim.scene.kinematics)
@functools.partial(jax.jit, static_argnames=("cfg", "floor", "skip_blocks"))
def scan_batch(
    keys,
    hfs: HeightField,
    base_pos,
    base_quat,
    cfg: LidarConfig,
    floor=None,
    skip_blocks: bool = True,
) -> Scan:
  """:func:`scan` of E envs (keys (E,), fields (E, rows, cols), poses (E, 3) / (E, 4)), the
  same as ``jax.vmap(scan)``; with ``cfg.method == "pooled"`` the rays of all envs are
  cast together (:func:`cast_rays_pooled`)."""
  if cfg.method != "pooled":
    return jax.vmap(
        lambda k, d, p, q: scan(
            k, HeightField(data=d, size=hfs.size, cell=hfs.cell), p, q, cfg, floor, skip_blocks
        )
    )(keys, hfs.data, base_pos, base_quat)
  origin, dirs = jax.vmap(lambda p, q: _pose_rays(p, q, cfg))(base_pos, base_quat)
  dist = cast_rays_pooled(hfs, origin, dirs, cfg.min_range, cfg.max_range, floor, skip_blocks)
  return jax.vmap(lambda k, o, v, d: _returns(k, o, v, d, cfg))(keys, origin, dirs, dist)
