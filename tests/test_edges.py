import jax
import jax.numpy as jnp
import numpy as np
import pytest

from superedge_jax.perception import edges as ED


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
  cfg = ED.EdgeConfig(half_side=1.0, grid=8, frame=frame, fill=-0.7)
  pts = np.concatenate([rng.uniform(-2, 2, (3000, 2)), rng.normal(0, 0.2, (3000, 1))], 1).astype(np.float32)
  valid = rng.uniform(size=3000) < 0.8
  a, b = np.array([-0.4, 0.1], np.float32), np.array([0.6, 0.9], np.float32)
  f = jax.jit(lambda p, v: ED.edge_heightfield(p, v, jnp.asarray(a), jnp.asarray(b), 0.3, cfg))(pts, valid)
  mean, cnt = _numpy_reference(pts.astype(np.float64), valid, a.astype(np.float64), b.astype(np.float64), 0.3, cfg)
  np.testing.assert_array_equal(np.asarray(f.counts), cnt)
  np.testing.assert_allclose(np.asarray(f.heights), mean, atol=1e-5)
  assert int(f.n_points) == int(cnt.sum())
  assert (cnt == 0).sum() == 0 or np.all(np.asarray(f.heights)[cnt == 0] == -0.7)


def test_edge_frame_rotates_with_the_edge():
  cfg = ED.EdgeConfig(half_side=1.0, grid=4, frame="edge")
  # one point 0.6 m ahead along the edge direction: lands in the +x half of the edge frame
  a, b = jnp.array([0.0, 0.0]), jnp.array([0.0, 2.0])  # edge points along +y
  p = jnp.array([[0.0, 1.6, 1.0]])
  f = ED.edge_heightfield(p, jnp.array([True]), a, b, 0.0, cfg)
  assert float(f.counts[1:3, 3].sum()) == 1.0  # row ~ y = 0, column x = +0.6


def test_labels_fall_flat_and_minimal_traversal():
  cfg = ED.EdgeConfig(corridor_width=0.3, min_samples=3)
  a, b = jnp.array([0.0, 0.0]), jnp.array([2.0, 0.0])
  t = jnp.arange(10.0)
  xs = jnp.linspace(0.0, 2.0, 10)
  xy = jnp.stack([xs, jnp.zeros(10)], 1)
  # staged drop: the robot fell at x ~ 1.2, every later sample carries the fall cost
  cost_fall = jnp.where(xs > 1.2, cfg.fall_cost, 0.0)
  fell = ED.edge_traversal_cost(xy, cost_fall, t, jnp.ones(10, bool), a, b, -1.0, cfg)
  assert float(fell.label) == 1.0 and bool(fell.keep) and int(fell.n_samples) == 10
  flat = ED.edge_traversal_cost(xy, jnp.zeros(10), t, jnp.ones(10, bool), a, b, -1.0, cfg)
  assert float(flat.label) == 0.0 and float(flat.cost) == 0.0
  # samples before the plan time and off the corridor do not count: minimally traversed
  off = xy.at[:, 1].set(jnp.where(jnp.arange(10) < 8, 1.0, 0.0))
  few = ED.edge_traversal_cost(off, jnp.zeros(10), t, jnp.ones(10, bool), a, b, 8.5, cfg)
  assert int(few.n_samples) == 1 and not bool(few.keep)


def test_bad_edge_config():
  with pytest.raises(ValueError, match="edges.frame"):
    ED.EdgeConfig(frame="polar").validate()
  with pytest.raises(ValueError, match="half_side"):
    ED.EdgeConfig(half_side=-1.0).validate()
  with pytest.raises(ValueError, match="grid=64"):
    ED.EdgeConfig(grid=64, half_side=1.0).validate(terrain_cell=0.2)
