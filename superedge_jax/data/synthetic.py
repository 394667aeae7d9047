"""A synthetic edge dataset with a known labelling rule, for tests and quick runs.

Each example is a G x G edge height field over a square of half side ``R``: a tilted plane
(traversable however steep it looks to a variance test) plus fine roughness, and with
probability ``bump_prob`` a Gaussian bump. The rule: label 1 (untraversable) iff the bump
is taller than ``threshold``. Observation is partial, as from a lidar behind the robot:
cells beyond a random occlusion line and a random fraction of the rest are unobserved,
filled with the empty value, and their point count is 0. Farther look-ahead indices see
less. The arrays have the same layout as the collected dataset (see ``EdgeBatch``).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from superedge_jax.data.batch import EdgeBatch


def make_synthetic(
    key,
    n: int,
    grid: int = 16,
    half_side: float = 1.0,
    threshold: float = 0.15,
    bump_prob: float = 0.6,
    max_bump: float = 0.3,
    max_tilt: float = 0.25,
    fill: float = 0.0,
    max_lookahead: int = 4,
) -> EdgeBatch:
  ks = jax.random.split(key, 10)
  c = (jnp.arange(grid) + 0.5) / grid * 2 * half_side - half_side
  x, y = jnp.meshgrid(c, c)
  tilt = jax.random.uniform(ks[0], (n, 2), minval=-max_tilt, maxval=max_tilt)
  rough = 0.02 * jax.random.normal(ks[1], (n, grid, grid))
  has = jax.random.uniform(ks[2], (n,)) < bump_prob
  h_b = jnp.where(has, jax.random.uniform(ks[3], (n,), minval=0.02, maxval=max_bump), 0.0)
  ctr = jax.random.uniform(ks[4], (n, 2), minval=-0.6, maxval=0.6) * half_side
  rad = jax.random.uniform(ks[5], (n,), minval=0.15, maxval=0.35) * half_side
  bump = h_b[:, None, None] * jnp.exp(
      -0.5
      * ((x - ctr[:, 0, None, None]) ** 2 + (y - ctr[:, 1, None, None]) ** 2)
      / rad[:, None, None] ** 2
  )
  field = tilt[:, 0, None, None] * x + tilt[:, 1, None, None] * y + rough + bump
  label = (h_b > threshold).astype(jnp.float32)
  look = jax.random.randint(ks[6], (n,), 0, max_lookahead + 1)
  dist = look * 1.0 + jax.random.uniform(ks[7], (n,)) * 1.0
  # occlusion: a random line; cells on the far side are unseen; farther edges see less
  ang = jax.random.uniform(ks[8], (n,), minval=0, maxval=2 * jnp.pi)
  proj = jnp.cos(ang)[:, None, None] * x + jnp.sin(ang)[:, None, None] * y
  cut = half_side * (1.0 - 0.35 * look)[:, None, None]
  seen = proj < cut
  drop = jax.random.uniform(ks[9], (n, grid, grid)) < (0.1 + 0.1 * look)[:, None, None]
  seen = seen & ~drop
  counts = jnp.where(seen, 1.0 + jnp.floor(4.0 * jnp.exp(-0.3 * dist))[:, None, None], 0.0)
  heights = jnp.where(seen, field, fill)
  return EdgeBatch(
      heights.astype(jnp.float32),
      counts.astype(jnp.float32),
      label,
      label * 10000.0,
      look.astype(jnp.int32),
      dist.astype(jnp.float32),
  )
