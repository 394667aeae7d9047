"""Terrain: the HeightField pytree, family generators, distributions and heightmap IO."""

from superedge_jax.sim.terrain.heightfield import (
    HeightField,
    grid_shape,
    grid_xy,
    height_at,
    make_heightfield,
    rms_slope,
)
from superedge_jax.sim.terrain.families import FAMILIES, DEFAULTS, generate, height_bounds, mixture_tiles, tile_of
from superedge_jax.sim.terrain.distributions import (
    TerrainDistribution,
    TerrainSample,
    distribution_from_dict,
    field_key,
    load_distribution,
    sample_terrain,
    sample_tiles,
    terrains_dir,
    tiled_mixture,
)
from superedge_jax.sim.terrain.io import load_heightmap, save_heightmap_png
