"""Terrain distributions (train / test), declared as JSON data in the top-level ``terrains/``.

A distribution file looks like::

  {"name": "train", "size": [10.0, 10.0], "cell": 0.1,
   "components": [{"family": "fractal", "weight": 1.0, "difficulty": [0.0, 1.0],
                   "params": {"max_amplitude": 0.3}}, ...]}

``sample_terrain(key, dist)`` draws one terrain (jittable and vmappable over keys): a
component by weight, a difficulty uniformly in its range, then the family's field.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Optional, Tuple

import jax
import jax.numpy as jnp
from flax import struct

from superedge_jax.sim.terrain import families
from superedge_jax.sim.terrain.heightfield import HeightField, grid_shape


def terrains_dir() -> Path:
  """The folder of distribution files: $SUPEREDGE_TERRAINS, else the package's terrains/ (in a
  checkout a link to the repository's terrains/, in a wheel a copy of it)."""
  env = os.environ.get("SUPEREDGE_TERRAINS")
  if env:
    return Path(env)
  return Path(__file__).resolve().parents[2] / "terrains"


@struct.dataclass
class Component:
  """One component of a terrain distribution: a family, its weight, difficulty range and parameters."""

  family: str
  weight: float
  difficulty: Tuple[float, float]
  params: Tuple[Tuple[str, object], ...]  # hashable, static
  label: str = ""  # the component's name in datasets and summaries ("": the family's)

  @property
  def name(self) -> str:
    return self.label or self.family

  @property
  def param_dict(self):
    return _thaw(self.params) if self.params else {}  # nested too (a mixture's family_params)


@struct.dataclass
class TerrainDistribution:
  """A weighted mixture of terrain families on one grid (``terrains/<name>.json``)."""

  name: str = struct.field(pytree_node=False)
  size: Tuple[float, float] = struct.field(pytree_node=False)
  cell: float = struct.field(pytree_node=False)
  components: Tuple[Component, ...] = struct.field(pytree_node=False)

  @property
  def shape(self):
    return grid_shape(self.size, self.cell)

  @property
  def family_names(self):
    """Each component's name (its ``name`` in the file, else its family), as datasets record it."""
    return tuple(c.name for c in self.components)

  def height_bounds(self):
    bs = [families.height_bounds(c.family, c.param_dict) for c in self.components]
    return min(b[0] for b in bs), max(b[1] for b in bs)


def _freeze(v):
  if isinstance(v, dict):
    return tuple(sorted((k, _freeze(x)) for k, x in v.items()))
  if isinstance(v, list):
    return tuple(_freeze(x) for x in v)
  return v


def _thaw(v):
  if (
      isinstance(v, tuple)
      and v
      and all(isinstance(x, tuple) and len(x) == 2 and isinstance(x[0], str) for x in v)
  ):
    return {k: _thaw(x) for k, x in v}
  if isinstance(v, tuple):
    return [_thaw(x) for x in v]
  return v


def distribution_from_dict(d: dict, source: str = "<dict>") -> TerrainDistribution:
  for key in ("name", "size", "cell", "components"):
    if key not in d:
      raise ValueError(f"terrain distribution {source} is missing key {key!r}")
  size = tuple(float(s) for s in d["size"])
  if len(size) != 2 or min(size) <= 0:
    raise ValueError(
        f"terrain distribution {source}: size must be two positive half extents, got {d['size']}"
    )
  cell = float(d["cell"])
  grid_shape(size, cell)  # validates divisibility
  comps = []
  if not d["components"]:
    raise ValueError(f"terrain distribution {source} has no components")
  for i, c in enumerate(d["components"]):
    fam = c.get("family")
    if fam not in families.FAMILIES:
      raise ValueError(
          f"terrain distribution {source}: component {i} has unknown family {fam!r}; "
          f"known: {sorted(families.FAMILIES)}"
      )
    w = float(c.get("weight", 1.0))
    if not w > 0:
      raise ValueError(f"terrain distribution {source}: component {i} weight must be > 0, got {w}")
    lo, hi = (float(x) for x in c.get("difficulty", (0.0, 1.0)))
    if not 0.0 <= lo <= hi <= 1.0:
      raise ValueError(
          f"terrain distribution {source}: component {i} difficulty must satisfy "
          f"0 <= lo <= hi <= 1, got {[lo, hi]}"
      )
    params = c.get("params", {})
    families._with_defaults(fam, params)  # validates the parameter names
    label = c.get("name", "")
    if not isinstance(label, str):
      raise ValueError(
          f"terrain distribution {source}: component {i} name must be a string, got {label!r}"
      )
    comps.append(Component(fam, w, (lo, hi), _freeze(params), label))
  names = [c.name for c in comps]
  dup = sorted({n for n in names if names.count(n) > 1})
  if dup:
    raise ValueError(
        f"terrain distribution {source}: components share the name(s) {dup}; give each a distinct "
        f'"name" (e.g. "stairs_down") so that datasets can tell them apart'
    )
  return TerrainDistribution(d["name"], size, cell, tuple(comps))


def load_distribution(name: str, directory: Optional[str] = None) -> TerrainDistribution:
  """Loads ``terrains/<name>.json`` (or a path to a JSON file)."""
  path = Path(name)
  if not path.suffix:
    path = Path(directory) if directory else terrains_dir()
    path = path / f"{name}.json"
  if not path.exists():
    avail = sorted(p.stem for p in path.parent.glob("*.json")) if path.parent.exists() else []
    raise FileNotFoundError(
        f"terrain distribution {name!r} not found at {path}; available: {avail}"
    )
  with open(path) as f:
    try:
      d = json.load(f)
    except json.JSONDecodeError as e:
      raise ValueError(f"terrain distribution file {path} is not valid JSON: {e}") from e
  return distribution_from_dict(d, str(path))


@struct.dataclass
class TerrainSample:
  """A terrain drawn from a distribution, with its component index and difficulty."""

  heightfield: HeightField
  component: jax.Array  # index into dist.components
  difficulty: jax.Array


def _keys(key):
  """(component, difficulty, field) keys of one draw."""
  return jax.random.split(key, 3)


def field_key(key) -> jax.Array:
  """The key ``sample_terrain(key, ...)`` hands its component's family (for
  ``families.mixture_tiles``: which family each tile of a drawn mixture holds)."""
  return _keys(key)[2]


def tiled_mixture(dist: TerrainDistribution):
  """The params of ``dist``'s component when it is one tiled ``mixture`` (``nav_test``), else None."""
  if len(dist.components) != 1 or dist.components[0].family != "mixture":
    return None
  return dist.components[0].param_dict


def sample_tiles(key, dist: TerrainDistribution) -> jax.Array:
  """(tiles, tiles) index into the mixture's ``families`` of each tile of the terrain
  ``sample_terrain(key, dist)`` draws, for a ``dist`` of one tiled mixture component."""
  p = tiled_mixture(dist)
  if p is None:
    raise ValueError(
        f"terrain distribution {dist.name!r} is not one mixture component: "
        f"{[c.family for c in dist.components]}"
    )
  return families.mixture_tiles(field_key(key), p)


def sample_terrain(key, dist: TerrainDistribution) -> TerrainSample:
  """Draws one terrain from ``dist``. Jittable; vmap over keys for a batch."""
  k_comp, k_diff, k_field = _keys(key)
  weights = jnp.asarray([c.weight for c in dist.components], jnp.float32)
  comp = jax.random.categorical(k_comp, jnp.log(weights))
  lo = jnp.asarray([c.difficulty[0] for c in dist.components])[comp]
  hi = jnp.asarray([c.difficulty[1] for c in dist.components])[comp]
  diff = lo + (hi - lo) * jax.random.uniform(k_diff)
  shape = dist.shape

  def branch(c):
    return lambda k, dd: families.generate(
        c.family, k, dd, shape, dist.size, dist.cell, _thaw(c.params) if c.params else {}
    )

  data = jax.lax.switch(comp, [branch(c) for c in dist.components], k_field, diff)
  return TerrainSample(HeightField(data, dist.size, dist.cell), comp.astype(jnp.int32), diff)
