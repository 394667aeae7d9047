import jax
import jax.numpy as jnp
import numpy as np
import pytest

from superedge_jax.perception import lidar
from superedge_jax.perception import memory
from superedge_jax.sim import terrain


def _pts(vals):
  return jnp.asarray([[v, 0.0, 0.0] for v in vals], jnp.float32)


def test_ring_order_and_wraparound():
  cfg = memory.MemoryConfig(capacity=5, policy="ring")
  mem = memory.init_memory(cfg)
  mem = memory.insert(mem, _pts([1, 2, 3]), jnp.array([True, False, True]), cfg)
  assert int(mem.count) == 2 and int(mem.head) == 2
  np.testing.assert_array_equal(np.asarray(mem.points[:2, 0]), [1, 3])
  mem = memory.insert(mem, _pts([4, 5, 6, 7]), jnp.ones(4, bool), cfg)
  # 6 points through 5 slots: the oldest (1) is overwritten by 7
  assert int(mem.count) == 5 and int(mem.head) == 1
  np.testing.assert_array_equal(np.asarray(mem.points[:, 0]), [7, 3, 4, 5, 6])
  # more new points than capacity: only the newest C are kept
  mem = memory.insert(mem, _pts(range(10, 22)), jnp.ones(12, bool), cfg)
  assert sorted(np.asarray(mem.points[:, 0]).tolist()) == [17, 18, 19, 20, 21]
  assert int(mem.count) == 5


def test_voxel_pruning_skips_occupied_voxels():
  cfg = memory.MemoryConfig(capacity=10, policy="voxel", voxel_size=1.0)
  mem = memory.init_memory(cfg)
  mem = memory.insert(mem, _pts([0.1, 0.5, 1.2, 3.3]), jnp.ones(4, bool), cfg)
  # 0.1 and 0.5 share voxel 0: only the first is stored
  assert int(mem.count) == 3
  np.testing.assert_allclose(np.asarray(mem.points[:3, 0]), [0.1, 1.2, 3.3])
  mem = memory.insert(mem, _pts([0.9, 1.9, 2.5]), jnp.ones(3, bool), cfg)
  assert int(mem.count) == 4  # only 2.5 lands in a new voxel
  assert float(mem.points[3, 0]) == pytest.approx(2.5)


@pytest.mark.slow
def test_vmapped_insert_equals_per_env():
  cfg = memory.MemoryConfig(capacity=64, policy="voxel", voxel_size=0.2)
  keys = jax.random.split(jax.random.key(0), 3)
  pts = jax.vmap(lambda k: jax.random.uniform(k, (40, 3)) * 2.0)(keys)
  valid = jax.vmap(lambda k: jax.random.uniform(k, (40,)) > 0.3)(keys)
  mems = jax.vmap(lambda p, v: memory.insert(memory.init_memory(cfg), p, v, cfg))(pts, valid)
  for i in range(3):
    one = memory.insert(memory.init_memory(cfg), pts[i], valid[i], cfg)
    np.testing.assert_array_equal(np.asarray(one.points), np.asarray(mems.points[i]))
    assert int(one.count) == int(mems.count[i])


@pytest.mark.slow
def test_voxel_memory_covers_more_of_the_world_after_a_long_walk():
  size, cell = (6.0, 6.0), 0.1
  shape = terrain.grid_shape(size, cell)
  hf = terrain.HeightField(
      terrain.generate("fractal", jax.random.key(0), 0.5, shape, size, cell), size, cell
  )
  lcfg = lidar.LidarConfig(azimuth_steps=120, max_range=6.0)
  cap = 3000
  cfgs = [
      memory.MemoryConfig(capacity=cap, policy="ring"),
      memory.MemoryConfig(capacity=cap, policy="voxel", voxel_size=0.2),
  ]

  @jax.jit
  def walk(key):
    xs = jnp.linspace(-4.0, 4.0, 40)

    def step(mems, inp):
      x, k = inp
      s = lidar.scan(k, hf, jnp.array([x, 0.5 * jnp.sin(x), 0.6]), jnp.array([1.0, 0, 0, 0]), lcfg)
      return tuple(memory.insert(m, s.points, s.valid, c) for m, c in zip(mems, cfgs)), None

    mems, _ = jax.lax.scan(
        step, tuple(memory.init_memory(c) for c in cfgs), (xs, jax.random.split(key, 40))
    )
    return mems

  ring, vox = walk(jax.random.key(1))
  assert int(ring.count) == cap and int(vox.count) <= cap
  u_ring = int(memory.unique_voxels(ring, 0.2))
  u_vox = int(memory.unique_voxels(vox, 0.2))
  assert u_vox > 1.25 * u_ring, (u_ring, u_vox)
  # the voxel memory spans more of the walk
  span = lambda m: float(np.ptp(np.asarray(m.points)[np.asarray(m.valid), 0]))
  assert span(vox) > span(ring)


def test_bad_config_rejected():
  with pytest.raises(ValueError, match="policy"):
    memory.MemoryConfig(policy="fifo").validate()
  with pytest.raises(ValueError, match="capacity"):
    memory.MemoryConfig(capacity=0).validate()
