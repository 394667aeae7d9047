import jax
import jax.numpy as jnp
import numpy as np
import pytest

from superedge_jax.sim import terrain

SHAPE, SIZE, CELL = (81, 81), (4.0, 4.0), 0.1
FAMS = [f for f in terrain.FAMILIES if f not in ("flat", "mixture")]


def _gen(name, key, diff, params=None):
  return terrain.generate(name, jax.random.key(key), diff, SHAPE, SIZE, CELL, params)


@pytest.mark.parametrize("name", FAMS + ["mixture"])
def test_deterministic_per_key_and_differs_across_keys(name):
  params = {"families": ["fractal", "bumps", "stairs"]} if name == "mixture" else None
  a = _gen(name, 0, 0.7, params)
  b = _gen(name, 0, 0.7, params)
  c = _gen(name, 1, 0.7, params)
  np.testing.assert_array_equal(a, b)
  assert float(jnp.abs(a - c).max()) > 1e-3
  assert np.all(np.isfinite(np.asarray(a)))


@pytest.mark.parametrize("name", FAMS)
def test_roughness_grows_with_difficulty(name):
  slopes = []
  for d in (0.0, 0.3, 0.6, 1.0):
    hf = terrain.HeightField(_gen(name, 3, d), SIZE, CELL)
    slopes.append(float(terrain.rms_slope(hf)))
  assert slopes[0] == 0.0
  assert all(b > a for a, b in zip(slopes, slopes[1:])), slopes


@pytest.mark.parametrize("name", FAMS)
def test_heights_within_declared_bounds_and_start_area_flat(name):
  lo, hi = terrain.height_bounds(name)
  h = np.asarray(_gen(name, 5, 1.0))
  assert h.min() >= lo - 1e-5 and h.max() <= hi + 1e-5
  x, y = np.meshgrid(np.linspace(-4, 4, 81), np.linspace(-4, 4, 81))
  assert np.abs(h[np.hypot(x, y) < 0.95]).max() < 1e-6


@pytest.mark.parametrize("name", ["bumps", "stairs", "slopes"])
def test_down_mirrors_the_profile_below_ground_and_rejects_other_values(name):
  up, down = _gen(name, 4, 0.8), _gen(name, 4, 0.8, {"down": 1})
  np.testing.assert_allclose(np.asarray(down), -np.asarray(up), atol=1e-6)
  assert float(up.max()) > 0.1  # a real profile, climbed from the start area with down = 0
  lo, hi = terrain.height_bounds(name, {"down": 1})
  assert (lo, hi) == (-terrain.height_bounds(name)[1], 0.0)
  with pytest.raises(ValueError, match="down=0.5"):
    _gen(name, 4, 0.8, {"down": 0.5})


def test_fractal_crest_lowers_the_hills_below_the_start_area():
  base, crest = np.asarray(_gen("fractal", 6, 0.8)), np.asarray(
      _gen("fractal", 6, 0.8, {"crest": 0.5})
  )
  x, y = np.meshgrid(np.linspace(-4, 4, 81), np.linspace(-4, 4, 81))
  far = np.hypot(x, y) > 1.5  # outside the start blend: the same hills, 0.5 x 0.8 x 1 m lower
  np.testing.assert_allclose(crest[far], base[far] - 0.4, atol=1e-5)
  assert np.abs(crest[np.hypot(x, y) < 0.95]).max() < 1e-6  # the start area stays at 0
  lo, hi = terrain.height_bounds("fractal", {"crest": 0.5})
  assert (lo, hi) == (-1.5, 0.5) and crest.min() >= lo and crest.max() <= hi
  for bad in (-0.1, 1.5, "high"):
    with pytest.raises(ValueError, match=f"crest={bad!r}"):
      _gen("fractal", 6, 0.8, {"crest": bad})


def test_components_named_apart_and_duplicates_rejected():
  comps = [{"family": "stairs"}, {"family": "stairs", "params": {"down": 1}}]
  with pytest.raises(ValueError, match=r"share the name\(s\) \['stairs'\]"):
    terrain.distribution_from_dict({"name": "x", "size": [4, 4], "cell": 0.1, "components": comps})
  comps[1]["name"] = "stairs_down"
  d = terrain.distribution_from_dict(
      {"name": "x", "size": [4, 4], "cell": 0.1, "components": comps}
  )
  assert d.family_names == ("stairs", "stairs_down") and d.height_bounds() == (-1.0, 1.0)
  with pytest.raises(ValueError, match="name must be a string"):
    terrain.distribution_from_dict(
        {"name": "x", "size": [4, 4], "cell": 0.1, "components": [{"family": "flat", "name": 3}]}
    )


def test_distributions_load_and_sample_vmapped():
  train, test = terrain.load_distribution("train"), terrain.load_distribution("test")
  assert "pits" not in train.family_names and "pits" in test.family_names
  fn = jax.jit(jax.vmap(lambda k: terrain.sample_terrain(k, train)))
  s = fn(jax.random.split(jax.random.key(0), 6))
  assert s.heightfield.data.shape == (6,) + train.shape
  assert s.component.shape == (6,) and np.all(np.asarray(s.component) < len(train.components))
  d = np.asarray(s.difficulty)
  assert np.all((d >= 0) & (d <= 1))


def test_every_shipped_distribution_fits_the_scene_and_nav_test_leaves_flat_tiles():
  from pathlib import Path

  from superedge_jax.sim import scene

  names = sorted(p.stem for p in (Path(__file__).parents[1] / "terrains").glob("*.json"))
  assert {"train", "test", "nav_test"} <= set(names)
  for n in names:
    d = terrain.load_distribution(n)
    scene.check_distribution(
        d, scene.widened(scene.SceneConfig(size=tuple(d.size), cell=d.cell), *d.height_bounds())
    )
    assert d.height_bounds()[0] >= -3.0 and d.height_bounds()[1] <= 3.0  # a scene a few metres deep
  nav = terrain.load_distribution("nav_test")
  h = np.asarray(
      jax.jit(jax.vmap(lambda k: terrain.sample_terrain(k, nav).heightfield.data))(
          jax.random.split(jax.random.key(3), 32)
      )
  )
  tiles = h[:, :200, :200].reshape(32, 4, 50, 4, 50)[
      :, :, 5:45, :, 5:45
  ]  # inside 4 x 4 tiles of 5 m
  flat = np.abs(tiles).max(axis=(2, 4)) < 1e-6
  assert 0.4 < flat.mean() < 0.6  # even odds of flat ground and a hazard (512 tiles)
  assert (np.abs(tiles).max(axis=(2, 4)) > 0.05).mean() > 0.3  # the others are real hazards
  # sample_tiles names each tile's family: the flat ones are flat, nearly all others are not
  p = terrain.tiled_mixture(nav)
  chosen = np.asarray(p["families"])[
      np.asarray(
          jax.vmap(lambda k: terrain.sample_tiles(k, nav))(jax.random.split(jax.random.key(3), 32))
      )
  ]
  assert np.all(flat[chosen == "flat"]) and (~flat[chosen != "flat"]).mean() > 0.9
  assert terrain.tiled_mixture(terrain.load_distribution("test")) is None
  with pytest.raises(ValueError, match="'test' is not one mixture component"):
    terrain.sample_tiles(jax.random.key(0), terrain.load_distribution("test"))


def test_bad_distribution_rejected_with_names(tmp_path):
  with pytest.raises(ValueError, match="unknown family 'lava'"):
    terrain.distribution_from_dict(
        {"name": "x", "size": [4, 4], "cell": 0.1, "components": [{"family": "lava"}]}
    )
  with pytest.raises(ValueError, match="difficulty"):
    terrain.distribution_from_dict(
        {
            "name": "x",
            "size": [4, 4],
            "cell": 0.1,
            "components": [{"family": "bumps", "difficulty": [0.5, 1.5]}],
        }
    )
  with pytest.raises(KeyError, match="max_hieght"):
    terrain.distribution_from_dict(
        {
            "name": "x",
            "size": [4, 4],
            "cell": 0.1,
            "components": [{"family": "bumps", "params": {"max_hieght": 1}}],
        }
    )
  with pytest.raises(ValueError, match="multiple of cell"):
    terrain.distribution_from_dict(
        {"name": "x", "size": [4.03, 4], "cell": 0.1, "components": [{"family": "bumps"}]}
    )
  with pytest.raises(FileNotFoundError, match="nope"):
    terrain.load_distribution("nope")


def test_heightmap_npy_and_png_round_trip(tmp_path):
  h = np.asarray(_gen("fractal", 2, 1.0), np.float64)
  np.save(tmp_path / "h.npy", h)
  hf = terrain.load_heightmap(tmp_path / "h.npy", cell=CELL)
  np.testing.assert_allclose(np.asarray(hf.data), h, atol=1e-6)
  assert hf.size == SIZE and hf.cell == CELL
  terrain.save_heightmap_png(hf, tmp_path / "h.png", z_range=(-1.0, 1.0))
  hf2 = terrain.load_heightmap(tmp_path / "h.png", cell=CELL, z_range=(-1.0, 1.0))
  np.testing.assert_allclose(np.asarray(hf2.data), h, atol=2.0 / 65535 + 1e-6)


def test_heightmap_loader_rejects_bad_input(tmp_path):
  bad = np.zeros((10, 10))
  bad[3, 4] = np.nan
  np.save(tmp_path / "nan.npy", bad)
  with pytest.raises(ValueError, match="non-finite.*row 3, col 4"):
    terrain.load_heightmap(tmp_path / "nan.npy", cell=0.1)
  np.save(tmp_path / "3d.npy", np.zeros((4, 4, 2)))
  with pytest.raises(ValueError, match="must be 2-D"):
    terrain.load_heightmap(tmp_path / "3d.npy", cell=0.1)
  with pytest.raises(FileNotFoundError):
    terrain.load_heightmap(tmp_path / "missing.npy", cell=0.1)
  with pytest.raises(ValueError, match="z_range"):
    terrain.load_heightmap(tmp_path / "3d.npy", cell=0.1, z_range=(0, 1))


def test_height_at_matches_vertices_and_triangles():
  h = np.asarray(_gen("bumps", 4, 1.0))
  hf = terrain.HeightField(jnp.asarray(h), SIZE, CELL)
  # at vertices
  assert abs(float(terrain.height_at(hf, -4.0 + 0.1 * 17, -4.0 + 0.1 * 9)) - h[9, 17]) < 1e-5
  # at the midpoint of the shared diagonal both triangles agree with the mean of its ends
  x, y = -4.0 + 0.1 * 20.5, -4.0 + 0.1 * 30.5
  assert abs(float(terrain.height_at(hf, x, y)) - 0.5 * (h[30, 20] + h[31, 21])) < 1e-5


def test_scattered_features_keep_their_density_on_a_larger_field():
  """Bumps and pits are densities: a field of 4x the area holds about 4x the bump volume
  and about 4x the pit area (counts would dilute them on the 50 m evaluation field)."""
  from superedge_jax.sim.terrain import families

  cell = 0.1
  out = {}
  for half in (5.0, 10.0):
    shape = terrain.grid_shape((half, half), cell)
    b = terrain.generate(
        "bumps", jax.random.key(3), 1.0, shape, (half, half), cell, {"start_radius": 0.0}
    )
    p = terrain.generate(
        "pits", jax.random.key(3), 1.0, shape, (half, half), cell, {"start_radius": 0.0}
    )
    out[half] = (float(jnp.sum(b)) * cell**2, float(jnp.mean(p < 0)))
  assert 2.5 < out[10.0][0] / out[5.0][0] < 6.0  # bump volume grows with the area
  assert 0.4 < out[10.0][1] / out[5.0][1] < 2.5  # pit area fraction stays about the same
  assert families.scattered_count(0.625, 400.0, "density") == 250
  with pytest.raises(ValueError, match="density=-1"):
    terrain.generate("bumps", jax.random.key(0), 1.0, (11, 11), (0.5, 0.5), 0.1, {"density": -1.0})


@pytest.mark.parametrize(
    "shape,size", [((81, 81), (4.0, 4.0)), ((41, 121), (6.0, 2.0)), ((9, 9), (0.4, 0.4))]
)
def test_windowed_bumps_equal_every_bump_on_the_whole_field(shape, size):
  """The generator evaluates each bump only near its centre (BUMP_CUTOFF largest radii);
  a plain NumPy sum over the whole field of every bump agrees within the cutoff's bound,
  also for bumps at the border and for a field smaller than one window."""
  from superedge_jax.sim.terrain import families

  p = {
      **families.COMMON_DEFAULTS,
      **families.DEFAULTS["bumps"],
      "start_radius": 0.0,
      "density": 2.0,
  }
  key = jax.random.key(7)
  got = np.asarray(terrain.generate("bumps", key, 1.0, shape, size, CELL, p), np.float64)
  n = families.scattered_count(p["density"], 4 * size[0] * size[1], "density")
  k_pos, k_h, k_r = jax.random.split(key, 3)
  c = np.asarray(jax.random.uniform(k_pos, (n, 2), minval=-1.0, maxval=1.0)) * np.asarray(size)
  h = np.asarray(jax.random.uniform(k_h, (n,), minval=0.3, maxval=1.0))
  r = np.asarray(jax.random.uniform(k_r, (n,), minval=p["min_radius"], maxval=p["max_radius"]))
  x = -size[0] + CELL * np.arange(shape[1])
  y = -size[1] + CELL * np.arange(shape[0])
  d2 = (x[None, None, :] - c[:, 0, None, None]) ** 2 + (y[None, :, None] - c[:, 1, None, None]) ** 2
  want = p["max_height"] * np.max(
      h[:, None, None] * np.exp(-0.5 * d2 / r[:, None, None] ** 2), axis=0
  )
  t = np.clip(
      np.hypot(x[None, :], y[:, None]) / p["start_blend"], 0.0, 1.0
  )  # the start area's blend
  want = want * t * t * (3.0 - 2.0 * t)
  bound = p["max_height"] * np.exp(-0.5 * families.BUMP_CUTOFF**2) + 1e-6
  assert want.max() > 0.1
  np.testing.assert_allclose(got, want, atol=bound, rtol=0)


def test_preview_draws_every_family_but_flat(tmp_path):
  from superedge_jax.sim.terrain.preview import preview
  import matplotlib.image as mpimg

  out = preview(str(tmp_path / "p" / "preview.png"), difficulties=(0.5,), distribution="tiny_train")
  img = mpimg.imread(out)
  assert (
      img.shape[0] > 100 and img.shape[1] > 2 * img.shape[0]
  )  # one row of the families side by side
