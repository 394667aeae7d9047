"""Terrain: the HeightField pytree, family generators, distributions and heightmap IO."""
from superedge_jax.terrain.heightfield import (HeightField, grid_shape, grid_xy, height_at,
                                               make_heightfield, rms_slope)
from superedge_jax.terrain.families import FAMILIES, DEFAULTS, generate, height_bounds, mixture_tiles, tile_of
from superedge_jax.terrain.distributions import (TerrainDistribution, TerrainSample,
                                                 distribution_from_dict, field_key, load_distribution,
                                                 sample_terrain, sample_tiles, terrains_dir, tiled_mixture)
from superedge_jax.terrain.io import load_heightmap, save_heightmap_png
