import jax
import jax.numpy as jnp
import numpy as np
import pytest

from superedge_jax.perception import edges


def _numpy_reference(points, valid, a, b, ref_z, cfg):
  g, r = cfg.grid, cfg.half_side
  mid = (a + b) / 2
  d = points[:, :2] - mid
  if cfg.frame == "edge":
    th = np.arctan2(*(b - a)[::-1])
    rot = np.array([[np.cos(th), np.sin(th)], [-np.sin(th), np.cos(th)]])
    d = d @ rot.T
  sums = np.zeros((g, g))
  cnt = np.zeros((g, g))
  for (x, y), z, v in zip(d, points[:, 2], valid):
    if v and abs(x) < r and abs(y) < r:
      i = min(int(np.floor((y + r) / (2 * r) * g)), g - 1)
      j = min(int(np.floor((x + r) / (2 * r) * g)), g - 1)
      sums[i, j] += z - ref_z
      cnt[i, j] += 1
  mean = np.where(cnt > 0, sums / np.maximum(cnt, 1), cfg.fill)
  return mean, cnt


@pytest.mark.parametrize("frame", ["world", "edge"])
def test_scatter_mean_matches_numpy(frame):
  rng = np.random.default_rng(0)
  cfg = edges.EdgeConfig(half_side=1.0, grid=8, frame=frame, fill=-0.7)
  pts = np.concatenate([rng.uniform(-2, 2, (3000, 2)), rng.normal(0, 0.2, (3000, 1))], 1).astype(
      np.float32
  )
  valid = rng.uniform(size=3000) < 0.8
  a, b = np.array([-0.4, 0.1], np.float32), np.array([0.6, 0.9], np.float32)
  f = jax.jit(lambda p, v: edges.edge_heightfield(p, v, jnp.asarray(a), jnp.asarray(b), 0.3, cfg))(
      pts, valid
  )
  mean, cnt = _numpy_reference(
      pts.astype(np.float64), valid, a.astype(np.float64), b.astype(np.float64), 0.3, cfg
  )
  np.testing.assert_array_equal(np.asarray(f.counts), cnt)
  np.testing.assert_allclose(np.asarray(f.heights), mean, atol=1e-5)
  assert int(f.n_points) == int(cnt.sum())
  assert (cnt == 0).sum() == 0 or np.all(np.asarray(f.heights)[cnt == 0] == -0.7)


def test_edge_frame_rotates_with_the_edge():
  cfg = edges.EdgeConfig(half_side=1.0, grid=4, frame="edge")
  # one point 0.6 m ahead along the edge direction: lands in the +x half of the edge frame
  a, b = jnp.array([0.0, 0.0]), jnp.array([0.0, 2.0])  # edge points along +y
  p = jnp.array([[0.0, 1.6, 1.0]])
  f = edges.edge_heightfield(p, jnp.array([True]), a, b, 0.0, cfg)
  assert float(f.counts[1:3, 3].sum()) == 1.0  # row ~ y = 0, column x = +0.6


def test_labels_fall_flat_and_minimal_traversal():
  cfg = edges.EdgeConfig(corridor_width=0.3, min_samples=3)
  a, b = jnp.array([0.0, 0.0]), jnp.array([2.0, 0.0])
  t = jnp.arange(10.0)
  xs = jnp.linspace(0.0, 2.0, 10)
  xy = jnp.stack([xs, jnp.zeros(10)], 1)
  # staged drop: the robot fell at x ~ 1.2, every later sample carries the fall cost
  cost_fall = jnp.where(xs > 1.2, cfg.fall_cost, 0.0)
  fell = edges.edge_traversal_cost(xy, cost_fall, t, jnp.ones(10, bool), a, b, -1.0, cfg)
  assert float(fell.label) == 1.0 and bool(fell.keep) and int(fell.n_samples) == 10
  flat = edges.edge_traversal_cost(xy, jnp.zeros(10), t, jnp.ones(10, bool), a, b, -1.0, cfg)
  assert float(flat.label) == 0.0 and float(flat.cost) == 0.0
  # samples before the plan time and off the corridor do not count: minimally traversed
  off = xy.at[:, 1].set(jnp.where(jnp.arange(10) < 8, 1.0, 0.0))
  few = edges.edge_traversal_cost(off, jnp.zeros(10), t, jnp.ones(10, bool), a, b, 8.5, cfg)
  assert int(few.n_samples) == 1 and not bool(few.keep)


def test_bad_edge_config():
  with pytest.raises(ValueError, match="edges.frame"):
    edges.EdgeConfig(frame="polar").validate()
  with pytest.raises(ValueError, match="half_side"):
    edges.EdgeConfig(half_side=-1.0).validate()
  with pytest.raises(ValueError, match="grid=64"):
    edges.EdgeConfig(grid=64, half_side=1.0).validate(terrain_cell=0.2)


def _field(data, size=(4.0, 4.0), cell=0.1):
  from superedge_jax.sim import terrain

  return terrain.HeightField(jnp.asarray(data, jnp.float32), size, cell)


@pytest.mark.parametrize("frame", ["world", "edge"])
def test_true_heights_of_a_flat_field_are_zero(frame):
  cfg = edges.EdgeConfig(frame=frame)
  hf = _field(np.zeros((81, 81)))
  h = edges.true_heightfield(hf, jnp.array([0.3, -0.2]), jnp.array([1.4, 0.9]), 0.0, cfg)
  assert h.shape == (cfg.grid, cfg.grid)
  np.testing.assert_array_equal(np.asarray(h), 0.0)
  # relative to the reference height, as the observed fields are
  h = edges.true_heightfield(
      _field(np.full((81, 81), 0.25)), jnp.array([0.0, 0.0]), jnp.array([1.0, 0.0]), 0.55, cfg
  )
  np.testing.assert_allclose(np.asarray(h), 0.25 - 0.55, atol=1e-6)


def test_true_heights_of_a_step_are_the_step_on_the_cells_beyond_it():
  # a 0.3 m step at x = 0.5 m (vertex columns from x >= 0.5 raised; MuJoCo's surface ramps over
  # the one terrain cell 0.4 < x < 0.5); the edge region [-1, 1] x [-1, 1] in 16 cells of 0.125 m
  x = -4.0 + 0.1 * np.arange(81)
  data = np.where(x[None, :] >= 0.5 - 1e-6, 0.3, 0.0) * np.ones((81, 1))
  cfg = edges.EdgeConfig(grid=16, half_side=1.0)
  h = np.asarray(
      edges.true_heightfield(_field(data), jnp.array([-0.5, 0.0]), jnp.array([0.5, 0.0]), 0.0, cfg)
  )
  centres = -1.0 + 0.125 * (np.arange(16) + 0.5)
  lo, hi = centres - 0.0625, centres + 0.0625  # each column's x extent
  np.testing.assert_allclose(h[:, hi <= 0.4], 0.0, atol=1e-6)
  np.testing.assert_allclose(h[:, lo >= 0.5], 0.3, atol=1e-6)
  ramp = (hi > 0.4) & (lo < 0.5)
  assert np.all((h[:, ramp] > 0.0) & (h[:, ramp] < 0.3))
  # the same step seen by an edge heading -x in the edge frame: mirrored columns
  he = np.asarray(
      edges.true_heightfield(
          _field(data),
          jnp.array([0.5, 0.0]),
          jnp.array([-0.5, 0.0]),
          0.0,
          edges.EdgeConfig(grid=16, half_side=1.0, frame="edge"),
      )
  )
  np.testing.assert_allclose(he, h[::-1, ::-1], atol=1e-5)


@pytest.mark.parametrize("frame", ["world", "edge"])
def test_true_heights_match_a_dense_point_cloud_binned_like_the_observed_ones(frame):
  # points sampled densely from the surface and binned by edge_heightfield approach the truth
  from superedge_jax.sim import terrain

  rng = np.random.default_rng(0)
  xs, ys = np.meshgrid(np.linspace(-4, 4, 81), np.linspace(-4, 4, 81))
  data = 0.2 * np.sin(1.3 * xs) * np.cos(0.9 * ys) + 0.05 * xs
  hf = _field(data)
  pts = rng.uniform(-2.5, 2.5, size=(200_000, 2)).astype(np.float32)
  z = np.asarray(jax.vmap(lambda x, y: terrain.height_at(hf, x, y))(pts[:, 0], pts[:, 1]))
  cloud = jnp.asarray(np.concatenate([pts, z[:, None]], 1))
  cfg = edges.EdgeConfig(frame=frame, grid=8)
  a, b = jnp.array([-0.4, 0.3]), jnp.array([0.7, 1.1])
  obs = edges.edge_heightfield(cloud, jnp.ones(len(pts), bool), a, b, 0.5, cfg)
  true = edges.true_heightfield(hf, a, b, 0.5, cfg, sub=8)
  assert float(obs.counts.min()) > 100
  np.testing.assert_allclose(np.asarray(obs.heights), np.asarray(true), atol=3e-3)
