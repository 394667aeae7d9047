"""Jittable terrain generators, one per family, and the family registry.

Every generator has the signature ``fn(key, difficulty, params, shape, size, cell)`` and
returns a ``(rows, cols)`` float32 array of heights in metres. ``difficulty`` in [0, 1]
may be traced (vmapped per env); ``params`` is a dict of static Python numbers.
Difficulty 0 is flat ground for every family, and each family's roughness grows with
difficulty. All families keep a flat start area around the terrain centre (radius
``params['start_radius']``) where the robot is reset, and each declares the height
bounds it can reach (``height_bounds``) so a scene can check its range before running.
Features that are scattered (bumps, pits, trenches) are given as densities, not counts, so
a larger field (the 50 x 50 m evaluation field) has the same terrain per square metre as
the 20 x 20 m collection field.
"""

from __future__ import annotations

import math
from typing import Callable, Dict, Tuple

import jax
import jax.numpy as jnp

from superedge_jax.sim.terrain.heightfield import grid_xy

Array = jax.Array

# Parameters shared by all families.
COMMON_DEFAULTS = {"start_radius": 1.0, "start_blend": 0.5}

DEFAULTS: Dict[str, Dict[str, float]] = {
    "flat": {},
    "fractal": {
        "max_amplitude": 1.0,
        "octaves": 4,
        "base_wavelength": 2.0,
        "persistence": 0.6,
        "crest": 0.0,
    },
    "bumps": {
        "max_height": 0.65,
        "density": 0.625,
        "min_radius": 0.15,
        "max_radius": 0.6,
        "down": 0.0,
    },
    "stairs": {"max_step": 0.25, "step_width": 0.35, "steps": 4, "down": 0.0},
    "slopes": {"max_angle_deg": 39.0, "period": 6.0, "down": 0.0},
    "pits": {
        "max_depth": 0.5,
        "trench_density": 0.4,
        "trench_width": 0.4,
        "pit_density": 0.05,
        "pit_size": 0.8,
    },
    "periodic_bumps": {"max_amplitude": 0.5, "wavelength": 1.2, "jitter": 0.3},
}
# Units of the density parameters: bumps per m^2 (``density``), pits per m^2
# (``pit_density``), trenches per metre of the field's longer side (``trench_density``).
# 0.625, 0.05 and 0.4 are 250 bumps, 20 pits and 8 trenches on a 20 x 20 m field.
# ``down`` (bumps, stairs, slopes): 0 raises the features above the ground (stairs and
# slopes climb first from the start line), 1 mirrors them below it (dents; stairs and
# slopes descend first).
# ``crest`` (fractal, in [0, 1]): the hills lowered by crest x their amplitude, so that the
# flat start area sits that much above its surroundings (a crest walked down from).


def scattered_count(density, extent: float, what: str) -> int:
  """The number of scattered features for ``density`` over ``extent`` (m^2 or m): at least 1."""
  if not (isinstance(density, (int, float)) and math.isfinite(density) and density >= 0):
    raise ValueError(f"terrain parameter {what}={density!r} must be a finite number >= 0")
  return max(1, int(round(density * extent)))


def _with_defaults(name: str, params) -> dict:
  if name not in DEFAULTS and name != "mixture":
    raise KeyError(f"unknown terrain family {name!r}; known: {sorted(FAMILIES)}")
  base = dict(COMMON_DEFAULTS)
  base.update(DEFAULTS.get(name, {}))
  for k in params or {}:
    if k not in base and name != "mixture":
      raise KeyError(f"unknown parameter {k!r} for terrain family {name!r}; known: {sorted(base)}")
  base.update(params or {})
  return base


def _start_mask(shape, size, cell, p):
  """1 far from the centre, 0 inside the start radius, smooth in between."""
  x, y = grid_xy(shape, size, cell)
  r = jnp.sqrt(x**2 + y**2)
  t = jnp.clip((r - p["start_radius"]) / max(p["start_blend"], 1e-6), 0.0, 1.0)
  return t * t * (3.0 - 2.0 * t)


def _value_noise(key, shape, size, wavelength):
  """Uniform [-1, 1] lattice noise with the given wavelength, bilinearly upsampled."""
  n_y = max(2, int(math.ceil(2 * size[1] / wavelength)) + 1)
  n_x = max(2, int(math.ceil(2 * size[0] / wavelength)) + 1)
  coarse = jax.random.uniform(key, (n_y, n_x), minval=-1.0, maxval=1.0)
  return jax.image.resize(coarse, shape, method="linear")


def flat(key, difficulty, p, shape, size, cell):
  del key, difficulty, p, size, cell
  return jnp.zeros(shape, jnp.float32)


def fractal(key, difficulty, p, shape, size, cell):
  octaves = int(p["octaves"])
  keys = jax.random.split(key, octaves)
  total, norm = jnp.zeros(shape), 0.0
  for i in range(octaves):
    w = p["persistence"] ** i
    total = total + w * _value_noise(keys[i], shape, size, p["base_wavelength"] / 2**i)
    norm += w
  crest = p["crest"]
  if not (isinstance(crest, (int, float)) and 0.0 <= crest <= 1.0):
    raise ValueError(f"terrain parameter crest={crest!r} must be a number in [0, 1]")
  return difficulty * p["max_amplitude"] * (total / norm - crest)


# A bump is evaluated on the window of cells within BUMP_CUTOFF of its field's largest radius
# around its centre; beyond it the Gaussian is below exp(-BUMP_CUTOFF**2 / 2) = 3.7e-6 of its
# height (2.4 um at the largest height). Evaluating every bump on the whole field made the
# collection's terrain resets cost more than a tenth of its physics (250 passes over the field).
BUMP_CUTOFF = 5.0


def bumps(key, difficulty, p, shape, size, cell):
  n = scattered_count(p["density"], 4 * size[0] * size[1], "density")
  k_pos, k_h, k_r = jax.random.split(key, 3)
  centres = jax.random.uniform(k_pos, (n, 2), minval=-1.0, maxval=1.0) * jnp.asarray(size)
  heights = jax.random.uniform(k_h, (n,), minval=0.3, maxval=1.0)
  radii = jax.random.uniform(k_r, (n,), minval=p["min_radius"], maxval=p["max_radius"])
  rows, cols = shape
  half = int(math.ceil(BUMP_CUTOFF * p["max_radius"] / cell))
  w_r, w_c = min(2 * half + 1, rows), min(2 * half + 1, cols)

  def one(acc, b):
    c, h, r = b
    # the window's corner, kept inside the field (a window as large as the field starts at 0)
    c0 = jnp.clip(jnp.round((c[0] + size[0]) / cell).astype(jnp.int32) - half, 0, cols - w_c)
    r0 = jnp.clip(jnp.round((c[1] + size[1]) / cell).astype(jnp.int32) - half, 0, rows - w_r)
    x = -size[0] + cell * (c0 + jnp.arange(w_c, dtype=jnp.int32)).astype(jnp.float32)
    y = -size[1] + cell * (r0 + jnp.arange(w_r, dtype=jnp.int32)).astype(jnp.float32)
    d2 = (x[None, :] - c[0]) ** 2 + (y[:, None] - c[1]) ** 2
    win = jax.lax.dynamic_slice(acc, (r0, c0), (w_r, w_c))
    return (
        jax.lax.dynamic_update_slice(
            acc, jnp.maximum(win, h * jnp.exp(-0.5 * d2 / r**2)), (r0, c0)
        ),
        None,
    )

  field, _ = jax.lax.scan(one, jnp.zeros(shape), (centres, heights, radii))
  return _sign(p) * difficulty * p["max_height"] * field


def _direction(key, shape, size, cell):
  theta = jax.random.uniform(key, (), minval=0.0, maxval=2 * jnp.pi)
  x, y = grid_xy(shape, size, cell)
  return x * jnp.cos(theta) + y * jnp.sin(theta)


def _triangle(d, period):
  """Triangle wave in [0, period / 2], 0 at d = 0."""
  m = jnp.mod(d, period)
  return period / 2 - jnp.abs(m - period / 2)


def _sign(p) -> float:
  """+1 (above the ground) or -1 (mirrored below it) from the family's ``down`` flag (0 or 1)."""
  if p["down"] not in (0, 1):
    raise ValueError(
        f"terrain parameter down={p['down']!r} must be 0 (above the ground) or 1 (mirrored below it)"
    )
  return -1.0 if p["down"] else 1.0


def stairs(key, difficulty, p, shape, size, cell):
  steps = int(p["steps"])
  d = _direction(key, shape, size, cell)
  period = 2 * steps * p["step_width"]
  level = jnp.minimum(jnp.floor(_triangle(d, period) / p["step_width"]), steps)
  return _sign(p) * difficulty * p["max_step"] * level


def slopes(key, difficulty, p, shape, size, cell):
  d = _direction(key, shape, size, cell)
  angle = difficulty * jnp.deg2rad(p["max_angle_deg"])
  return _sign(p) * jnp.tan(angle) * _triangle(d, p["period"])


def pits(key, difficulty, p, shape, size, cell):
  k_t, k_p = jax.random.split(key)
  x, y = grid_xy(shape, size, cell)
  nt = scattered_count(p["trench_density"], 2 * max(size), "trench_density")
  kt1, kt2 = jax.random.split(k_t)
  theta = jax.random.uniform(kt1, (nt,), minval=0.0, maxval=jnp.pi)
  offset = jax.random.uniform(kt2, (nt,), minval=-1.0, maxval=1.0) * max(size)
  dist = jnp.abs(
      x[None] * jnp.cos(theta)[:, None, None]
      + y[None] * jnp.sin(theta)[:, None, None]
      - offset[:, None, None]
  )
  hole = jnp.any(dist < p["trench_width"] / 2, axis=0)
  npit = scattered_count(p["pit_density"], 4 * size[0] * size[1], "pit_density")
  kp1, kp2 = jax.random.split(k_p)
  centres = jax.random.uniform(kp1, (npit, 2), minval=-1.0, maxval=1.0) * jnp.asarray(size)
  side = jax.random.uniform(kp2, (npit,), minval=0.5, maxval=1.0) * p["pit_size"]
  inside = (jnp.abs(x[None] - centres[:, 0, None, None]) < side[:, None, None] / 2) & (
      jnp.abs(y[None] - centres[:, 1, None, None]) < side[:, None, None] / 2
  )
  hole = hole | jnp.any(inside, axis=0)
  return -difficulty * p["max_depth"] * hole.astype(jnp.float32)


def periodic_bumps(key, difficulty, p, shape, size, cell):
  k_phase, k_jit = jax.random.split(key)
  phase = jax.random.uniform(k_phase, (2,), minval=0.0, maxval=2 * jnp.pi)
  x, y = grid_xy(shape, size, cell)
  k = 2 * jnp.pi / p["wavelength"]
  base = (0.5 + 0.5 * jnp.sin(k * x + phase[0])) * (0.5 + 0.5 * jnp.sin(k * y + phase[1]))
  mod = 1.0 + p["jitter"] * _value_noise(k_jit, shape, size, p["wavelength"])
  return difficulty * p["max_amplitude"] * base * mod / (1.0 + p["jitter"])


FAMILIES: Dict[str, Callable] = {
    "flat": flat,
    "fractal": fractal,
    "bumps": bumps,
    "stairs": stairs,
    "slopes": slopes,
    "pits": pits,
    "periodic_bumps": periodic_bumps,
}


def height_bounds(name: str, params=None) -> Tuple[float, float]:
  """The (min, max) height in metres that family ``name`` can produce at difficulty 1."""
  p = _with_defaults(name, params)
  if name == "mixture":
    bs = [height_bounds(f, p.get("family_params", {}).get(f)) for f in p["families"]]
    return min(b[0] for b in bs), max(b[1] for b in bs)

  def signed(lo_hi):  # bumps, stairs and slopes mirrored below the ground with down = 1
    return (-lo_hi[1], 0.0) if p.get("down") else lo_hi

  return {
      "flat": (0.0, 0.0),
      "fractal": (
          -p.get("max_amplitude", 0) * (1 + p.get("crest", 0)),
          p.get("max_amplitude", 0) * (1 - p.get("crest", 0)),
      ),
      "bumps": signed((0.0, p.get("max_height", 0))),
      "stairs": signed((0.0, p.get("max_step", 0) * p.get("steps", 0))),
      "slopes": signed(
          (0.0, math.tan(math.radians(p.get("max_angle_deg", 0))) * p.get("period", 0) / 2)
      ),
      "pits": (-p.get("max_depth", 0), 0.0),
      "periodic_bumps": (0.0, p.get("max_amplitude", 0)),
  }[name]


def mixture_tiles(key, p) -> Array:
  """(tiles, tiles) index into ``p["families"]`` of each tile of the mixture drawn from ``key``
  (row = y, column = x, from the field's (-x, -y) corner)."""
  names = tuple(p["families"])
  tiles = int(p.get("tiles", 4))
  return jax.random.randint(jax.random.split(key, len(names) + 1)[0], (tiles, tiles), 0, len(names))


def tile_of(xy, size, tiles: int):
  """(row, column) of the mixture tile under world points ``xy`` (..., 2) of a field of
  half-extents ``size``, clipped to the field (row = y, column = x, as mixture_tiles)."""
  xy = jnp.asarray(xy, jnp.float32)
  col = jnp.floor((xy[..., 0] + size[0]) / (2 * size[0]) * tiles).astype(jnp.int32)
  row = jnp.floor((xy[..., 1] + size[1]) / (2 * size[1]) * tiles).astype(jnp.int32)
  return jnp.clip(row, 0, tiles - 1), jnp.clip(col, 0, tiles - 1)


def mixture(key, difficulty, p, shape, size, cell):
  """Tiles the square into ``tiles x tiles`` blocks, each from one of ``families``."""
  names = tuple(p["families"])
  tiles = int(p.get("tiles", 4))
  k_fam = jax.random.split(key, len(names) + 1)[1:]
  fields = jnp.stack(
      [
          FAMILIES[n](
              k,
              difficulty,
              {
                  **_with_defaults(n, p.get("family_params", {}).get(n)),
                  "start_radius": 0.0,
                  "start_blend": 1e-6,
              },
              shape,
              size,
              cell,
          )
          for n, k in zip(names, k_fam)
      ]
  )
  choice = mixture_tiles(key, p)
  rows, cols = shape
  ti = jnp.minimum(jnp.arange(rows) * tiles // rows, tiles - 1)
  tj = jnp.minimum(jnp.arange(cols) * tiles // cols, tiles - 1)
  idx = choice[ti[:, None], tj[None, :]]
  return jnp.take_along_axis(fields, idx[None], axis=0)[0]


FAMILIES["mixture"] = mixture


def generate(name: str, key, difficulty, shape, size, cell, params=None) -> Array:
  """Heights for family ``name``: the family's field with the flat start area applied."""
  if name not in FAMILIES:
    raise KeyError(f"unknown terrain family {name!r}; known: {sorted(FAMILIES)}")
  p = _with_defaults(name, params)
  if name == "mixture" and not p.get("families"):
    raise ValueError("terrain family 'mixture' needs a non-empty params['families'] list")
  h = FAMILIES[name](key, jnp.asarray(difficulty, jnp.float32), p, shape, size, cell)
  return (h * _start_mask(shape, size, cell, p)).astype(jnp.float32)
