"""The HeightField pytree: one terrain, in world metres, on a regular grid.

Convention (the same as MuJoCo's ``hfield`` geom placed at the world origin):
``data[r, c]`` is the surface height in metres at
``x = -size[0] + c * cell``, ``y = -size[1] + r * cell``; rows run along y,
columns along x. Each cell is split into two triangles along the diagonal from
vertex ``(r, c)`` to ``(r + 1, c + 1)``.
"""

from __future__ import annotations

from typing import Tuple

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct


@struct.dataclass
class HeightField:
  """A terrain height field (a pytree): heights on a grid of half extents ``size`` and spacing ``cell``."""

  data: jax.Array  # (rows, cols) heights in metres (leading batch dims allowed)
  size: Tuple[float, float] = struct.field(pytree_node=False)  # half extents (x, y), m
  cell: float = struct.field(pytree_node=False)  # grid spacing, m

  @property
  def shape(self) -> Tuple[int, int]:
    return tuple(self.data.shape[-2:])

  @property
  def nrow(self) -> int:
    return self.data.shape[-2]

  @property
  def ncol(self) -> int:
    return self.data.shape[-1]


def grid_shape(size: Tuple[float, float], cell: float) -> Tuple[int, int]:
  """(rows, cols) of a grid with half extents ``size`` and spacing ``cell``."""
  if cell <= 0:
    raise ValueError(f"cell size must be positive, got cell={cell}")
  cols = (2.0 * size[0]) / cell
  rows = (2.0 * size[1]) / cell
  for name, n in (("x", cols), ("y", rows)):
    if abs(n - round(n)) > 1e-6 or round(n) < 1:
      raise ValueError(
          f"terrain extent 2*size along {name} must be a positive multiple of cell={cell}; "
          f"got size={size}"
      )
  return int(round(rows)) + 1, int(round(cols)) + 1


def make_heightfield(data, size: Tuple[float, float], cell: float) -> HeightField:
  """Builds a HeightField, checking that the data shape matches size and cell."""
  rows, cols = grid_shape(size, cell)
  if tuple(np.shape(data)[-2:]) != (rows, cols):
    raise ValueError(
        f"height data shape {tuple(np.shape(data))} does not match size={size}, cell={cell} "
        f"(expected (..., {rows}, {cols}))"
    )
  return HeightField(
      data=jnp.asarray(data, jnp.float32), size=tuple(float(s) for s in size), cell=float(cell)
  )


def grid_xy(hf_or_shape, size=None, cell=None):
  """World x (cols) and y (rows) coordinates of the grid vertices, each (rows, cols)."""
  if isinstance(hf_or_shape, HeightField):
    (rows, cols), size, cell = hf_or_shape.shape, hf_or_shape.size, hf_or_shape.cell
  else:
    rows, cols = hf_or_shape
  x = -size[0] + cell * jnp.arange(cols, dtype=jnp.float32)
  y = -size[1] + cell * jnp.arange(rows, dtype=jnp.float32)
  return jnp.meshgrid(x, y)  # (rows, cols) each


def height_at(hf: HeightField, x, y):
  """Surface height at world (x, y) on MuJoCo's triangulated surface (single hf, no batch)."""
  fc = (x + hf.size[0]) / hf.cell
  fr = (y + hf.size[1]) / hf.cell
  c = jnp.clip(jnp.floor(fc), 0, hf.ncol - 2).astype(jnp.int32)
  r = jnp.clip(jnp.floor(fr), 0, hf.nrow - 2).astype(jnp.int32)
  u = fc - c  # along x
  v = fr - r  # along y
  h00 = hf.data[r, c]
  h01 = hf.data[r, c + 1]
  h10 = hf.data[r + 1, c]
  h11 = hf.data[r + 1, c + 1]
  # triangle A: (r,c),(r,c+1),(r+1,c+1) where u >= v; triangle B: (r,c),(r+1,c),(r+1,c+1)
  ha = h00 + u * (h01 - h00) + v * (h11 - h01)
  hb = h00 + v * (h10 - h00) + u * (h11 - h10)
  return jnp.where(u >= v, ha, hb)


def rms_slope(hf: HeightField):
  """Root-mean-square gradient magnitude (dimensionless) of the surface."""
  d = hf.data
  gx = jnp.diff(d, axis=-1)[..., :-1, :] / hf.cell
  gy = jnp.diff(d, axis=-2)[..., :, :-1] / hf.cell
  return jnp.sqrt(jnp.mean(gx**2 + gy**2, axis=(-2, -1)))
