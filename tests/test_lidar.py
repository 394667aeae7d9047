import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from superedge_jax.perception import lidar
from superedge_jax.perception import ray_reference
from superedge_jax.sim import scene
from superedge_jax.sim import terrain

CFG = scene.SceneConfig(size=(3.0, 2.0), cell=0.1, z_min=-1.0, z_max=1.6)
SHAPE = terrain.grid_shape(CFG.size, CFG.cell)


def _terrain(seed):
  k1, k2, k3 = jax.random.split(jax.random.key(seed), 3)
  p = {"start_radius": 0.0}
  h = (
      terrain.generate("bumps", k1, 1.0, SHAPE, CFG.size, CFG.cell, p)
      + terrain.generate("fractal", k2, 1.0, SHAPE, CFG.size, CFG.cell, p)
      + terrain.generate("stairs", k3, 0.5, SHAPE, CFG.size, CFG.cell, p)
  )
  return terrain.HeightField(h, CFG.size, CFG.cell)


@pytest.fixture(scope="module", params=lidar.METHODS)
def caster(request):
  floor = CFG.z_min - CFG.base_depth
  return jax.jit(
      lambda hf, o, v: lidar.cast_rays(hf, o, v, 0.0, 100.0, floor=floor, method=request.param)
  )


def _random_rays(rng, hf, n):
  """n rays, exactly (a fixed count, so a jitted caster compiles once for every field)."""
  m = 2 * n
  o = np.stack(
      [rng.uniform(-3.6, 3.6, m), rng.uniform(-2.6, 2.6, m), rng.uniform(-0.2, 1.6, m)], -1
  )
  ground = np.asarray(jax.vmap(lambda x, y: terrain.height_at(hf, x, y))(o[:, 0], o[:, 1]))
  inside = (np.abs(o[:, 0]) <= CFG.size[0]) & (np.abs(o[:, 1]) <= CFG.size[1])
  o = o[~inside | (o[:, 2] > ground + 1e-3)]  # a lidar is never inside the ground
  assert len(o) >= n, len(o)
  o = o[:n]
  v = rng.normal(size=o.shape)
  v[:, 2] -= 0.7
  v /= np.linalg.norm(v, axis=1, keepdims=True)
  return o.astype(np.float32), v.astype(np.float32)


@pytest.mark.slow
def test_matches_mujoco_mj_ray(caster):
  rng = np.random.default_rng(0)
  agree, total, max_err, hits = 0, 0, 0.0, 0
  gg = np.array([1, 0, 0, 0, 0, 0], np.uint8)  # terrain only (robot geoms are groups 2, 3)
  gid = np.zeros(1, np.int32)
  x, y = terrain.grid_xy(SHAPE, CFG.size, CFG.cell)
  flat_tiles = terrain.HeightField(jnp.where((x > 0.5) & (y < 0.0), 0.3, 0.0), CFG.size, CFG.cell)
  for hf in [_terrain(0), _terrain(1), _terrain(2), flat_tiles]:
    m = scene.build_scene(CFG, hf).mj_model
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    o, v = _random_rays(rng, hf, 3600)
    t = np.asarray(caster(hf, o, v))
    ref = np.array(
        [
            mujoco.mj_ray(m, d, o[i].astype(np.float64), v[i].astype(np.float64), gg, 1, -1, gid)
            for i in range(len(o))
        ]
    )
    both = (ref >= 0) & (t >= 0)
    agree += np.sum((ref >= 0) == (t >= 0))
    total += len(o)
    hits += both.sum()
    max_err = max(max_err, float(np.abs(t[both] - ref[both]).max()))
    # hit points lie on the surface (rays from inside the extents)
    p = o[both] + t[both, None] * v[both]
    ins = (np.abs(p[:, 0]) < CFG.size[0] - 1e-3) & (np.abs(p[:, 1]) < CFG.size[1] - 1e-3)
    h = np.asarray(jax.vmap(lambda x, y: terrain.height_at(hf, x, y))(p[ins, 0], p[ins, 1]))
    assert np.abs(p[ins, 2] - h).max() < 1e-4
  assert total >= 10000
  assert agree / total >= 0.999, agree / total
  assert hits > 3000
  assert max_err < 1e-3, max_err


def test_thin_spike_is_hit_by_grazing_ray(caster):
  h = jnp.zeros(SHAPE).at[10, 17].set(1.0)  # one vertex 1 m tall at x=-1.3, y=-1.0
  hf = terrain.HeightField(h, CFG.size, CFG.cell)
  # A horizontal ray at 0.9 m passing 1 mm from the spike's apex line: the spike is a thin
  # pyramid (base 0.2 m wide at z=0, ~0.02 m wide at 0.9 m), so a ray through x=-1.3 hits.
  o = jnp.array([[-1.3 + 0.001, 1.5, 0.9], [-1.3 + 0.05, 1.5, 0.9]])
  v = jnp.array([[0.0, -1.0, 0.0], [0.0, -1.0, 0.0]])
  t = np.asarray(caster(hf, o, v))
  assert t[0] > 0 and abs(t[0] - 2.5) < 0.02, t
  assert t[1] == lidar.MISS  # 5 cm to the side passes the spike at that height
  m = scene.build_scene(CFG, hf).mj_model
  d = mujoco.MjData(m)
  mujoco.mj_forward(m, d)
  ref = mujoco.mj_ray(
      m,
      d,
      np.asarray(o[0], np.float64),
      np.asarray(v[0], np.float64),
      np.array([1, 0, 0, 0, 0, 0], np.uint8),
      1,
      -1,
      np.zeros(1, np.int32),
  )
  assert abs(ref - t[0]) < 1e-3


@pytest.mark.slow
def test_range_limits_and_miss_sentinel():
  hf = terrain.HeightField(jnp.zeros(SHAPE), CFG.size, CFG.cell)
  o = jnp.array([[0.0, 0.0, 1.0]] * 3)
  v = jnp.array([[0.0, 0.0, -1.0], [0.0, 0.0, 1.0], [0.0, 0.0, -1.0]])
  t = np.asarray(lidar.cast_rays(hf, o, v, 0.0, 100.0))
  assert t[0] == pytest.approx(1.0, abs=1e-6) and t[1] == lidar.MISS
  assert float(lidar.cast_rays(hf, o[:1], v[:1], 0.0, 0.5)[0]) == lidar.MISS  # beyond max range
  assert (
      float(lidar.cast_rays(hf, o[:1], v[:1], 1.5, 5.0)[0]) == lidar.MISS
  )  # nearer than min range


def test_scan_pattern_follows_base_pose_and_reports_valid_points():
  cfg = lidar.LidarConfig(azimuth_steps=90, max_range=10.0)
  hf = terrain.HeightField(jnp.zeros(SHAPE), CFG.size, CFG.cell)
  d = lidar.scan_directions(cfg)
  assert d.shape == (16 * 90, 3)
  el = np.rad2deg(np.arcsin(d[:, 2]))
  assert el.min() == pytest.approx(-15) and el.max() == pytest.approx(15)
  yaw = 0.7
  q = jnp.array([np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)])
  s = jax.jit(lambda k, p, q: lidar.scan(k, hf, p, q, cfg))(
      jax.random.key(0), jnp.array([0.5, 0.2, 0.5]), q
  )
  pts = np.asarray(s.points)[np.asarray(s.valid)]
  assert len(pts) > 0 and np.allclose(pts[:, 2], 0.0, atol=1e-4)  # flat ground
  # upward channels never hit flat ground
  assert not np.asarray(s.valid)[d[:, 2] > 0].any()
  # the sensor sits at the rotated mount: points are symmetric about the sensor's xy
  mount = np.array([0.5, 0.2]) + np.array(
      [[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]]
  ) @ np.array(cfg.mount[:2])
  low = np.asarray(s.valid)[:90]  # channel 0: -15 degrees
  assert low.sum() > 20
  r = np.linalg.norm(np.asarray(s.points)[:90][low, :2] - mount, axis=1)
  expect = (0.5 + cfg.mount[2]) / np.tan(np.deg2rad(15))
  np.testing.assert_allclose(r, expect, atol=1e-3)


def test_pitched_lidar_looks_down_ahead_and_up_behind():
  flat = lidar.scan_directions(lidar.LidarConfig(azimuth_steps=8))
  d = lidar.scan_directions(lidar.LidarConfig(azimuth_steps=8, pitch_deg=20.0))
  np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-6)
  el = np.rad2deg(np.arcsin(np.clip(d[:, 2], -1, 1))).reshape(
      16, 8
  )  # azimuth 0 = ahead, 4 = behind
  np.testing.assert_allclose(el[:, 0], np.linspace(-35, -5, 16), atol=1e-4)
  np.testing.assert_allclose(el[:, 4], np.linspace(5, 35, 16), atol=1e-4)
  # sideways (azimuth 90 deg) a ray keeps its heading across and its height shrinks by cos(pitch)
  side = d.reshape(16, 8, 3)[:, 2]
  np.testing.assert_allclose(
      side[:, 2], flat.reshape(16, 8, 3)[:, 2, 2] * np.cos(np.deg2rad(20.0)), atol=1e-6
  )
  np.testing.assert_allclose(side[:, 1], flat.reshape(16, 8, 3)[:, 2, 1], atol=1e-6)
  with pytest.raises(ValueError, match="pitch_deg.*95"):
    lidar.LidarConfig(pitch_deg=95.0).validate()


@pytest.mark.slow
def test_noise_and_dropout():
  cfg = lidar.LidarConfig(azimuth_steps=180, range_noise=0.02, dropout=0.3)
  hf = terrain.HeightField(jnp.zeros(SHAPE), CFG.size, CFG.cell)
  q = jnp.array([1.0, 0, 0, 0])
  clean = lidar.scan(
      jax.random.key(1), hf, jnp.array([0.0, 0.0, 0.5]), q, lidar.LidarConfig(azimuth_steps=180)
  )
  s = lidar.scan(jax.random.key(1), hf, jnp.array([0.0, 0.0, 0.5]), q, cfg)
  frac = np.asarray(s.valid).sum() / np.asarray(clean.valid).sum()
  assert 0.6 < frac < 0.8
  both = np.asarray(s.valid & clean.valid)
  dev = np.asarray(s.distance - clean.distance)[both]
  assert 0.01 < dev.std() < 0.03


@pytest.mark.slow
def test_flat_ground_oblique_rays_hit_and_block_skipping_changes_nothing():
  hf = terrain.HeightField(jnp.zeros(SHAPE), CFG.size, CFG.cell)
  rng = np.random.default_rng(5)
  n = 400
  o = np.stack([rng.uniform(-2.5, 2.5, n), rng.uniform(-1.5, 1.5, n), np.full(n, 0.7)], 1).astype(
      np.float32
  )
  el = np.deg2rad(rng.uniform(-15, -3, n))
  az = rng.uniform(0, 2 * np.pi, n)
  v = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], 1).astype(np.float32)
  t = np.asarray(lidar.cast_rays(hf, o, v, 0.0, 100.0))
  expect = 0.7 / -v[:, 2]
  p = o + expect[:, None] * v
  on = (np.abs(p[:, 0]) < CFG.size[0]) & (np.abs(p[:, 1]) < CFG.size[1])
  np.testing.assert_allclose(t[on], expect[on], rtol=1e-5)
  rough = _terrain(7)
  o2, v2 = _random_rays(rng, rough, 2000)
  a = np.asarray(lidar.cast_rays(rough, o2, v2, 0.0, 100.0, skip_blocks=True))
  b = np.asarray(lidar.cast_rays(rough, o2, v2, 0.0, 100.0, skip_blocks=False))
  np.testing.assert_allclose(a, b, atol=1e-5)
  # the fixed-work column caster gives the same distances, also with range limits that cut
  # rays short (max_range 2 m bounds its column count) and on flat ground
  for lo, hi in [(0.0, 100.0), (0.3, 2.0)]:
    ref = np.asarray(lidar.cast_rays(rough, o2, v2, lo, hi))
    col = np.asarray(lidar.cast_rays(rough, o2, v2, lo, hi, method="columns"))
    np.testing.assert_allclose(col, ref, atol=1e-5)
    for m in ("compact", "tiered", "pooled"):
      np.testing.assert_allclose(
          np.asarray(lidar.cast_rays(rough, o2, v2, lo, hi, method=m)), ref, atol=1e-5
      )
  np.testing.assert_allclose(
      np.asarray(lidar.cast_rays(hf, o, v, 0.0, 100.0, method="columns")), t, atol=1e-5
  )
  with pytest.raises(ValueError, match="method"):
    lidar.cast_rays(hf, o, v, method="march")


@pytest.mark.slow
def test_pooled_caster_reads_each_rays_own_field_in_small_batches():
  """Three different fields (flat, rough, rough): the pooled caster, with tiny batches that
  send rays of all three envs through many gathered batches together, gives each ray its
  own field's traversal distance; scan_batch pooled equals vmapped per-env scans."""
  fields = [terrain.HeightField(jnp.zeros(SHAPE), CFG.size, CFG.cell), _terrain(3), _terrain(4)]
  rng = np.random.default_rng(8)
  o, v = (np.stack(x) for x in zip(*[_random_rays(rng, f, 500) for f in fields]))
  ref = np.stack(
      [np.asarray(lidar.cast_rays(f, oo, vv, 0.3, 8.0)) for f, oo, vv in zip(fields, o, v)]
  )
  hfs = terrain.HeightField(jnp.stack([f.data for f in fields]), CFG.size, CFG.cell)
  for levels in (None, ((7, 3), (5, 9), (3, None))):
    got = np.asarray(
        jax.jit(lambda o, v: lidar.cast_rays_pooled(hfs, o, v, 0.3, 8.0, levels=levels))(o, v)
    )
    np.testing.assert_allclose(got, ref, atol=1e-5)
  assert (ref[1:] >= 0).mean() > 0.3 and (ref < 0).mean() > 0.05
  cfg = lidar.LidarConfig(azimuth_steps=24, max_range=5.0, range_noise=0.01, dropout=0.1)
  keys = jax.random.split(jax.random.key(1), 3)
  pos = jnp.array([[0.0, 0.0, 1.0], [1.0, -0.5, 1.4], [-1.5, 1.0, 1.2]])
  quat = jnp.tile(jnp.array([0.96, 0.0, 0.1, 0.26]), (3, 1))
  quat = quat / jnp.linalg.norm(quat, axis=1, keepdims=True)
  per_env = lidar.scan_batch(keys, hfs, pos, quat, cfg)
  pooled = lidar.scan_batch(keys, hfs, pos, quat, dataclasses.replace(cfg, method="pooled"))
  np.testing.assert_array_equal(np.asarray(pooled.valid), np.asarray(per_env.valid))
  np.testing.assert_allclose(np.asarray(pooled.distance), np.asarray(per_env.distance), atol=1e-5)
  with pytest.raises(ValueError, match=r"\(3, 41, 61\)"):
    lidar.cast_rays_pooled(hfs, o[0], v[0])


def test_compact_caster_finishes_every_ray_in_small_batches():
  """With 2 first iterations and batches of 7 rays, most of the 2,000 rays go through many
  gathered batches; every one must come back with the traversal's distance."""
  rough = _terrain(11)
  o, v = _random_rays(np.random.default_rng(5), rough, 2000)
  b = lidar.hit_bounds(rough)
  ref = np.asarray(lidar.cast_rays(rough, o, v, 0.3, 8.0))
  got = np.asarray(
      jax.jit(
          lambda o, v: ray_reference.cast_rays_compact(
              rough, b, o, v, 0.3, 8.0, first_iters=2, batch=7
          )
      )(o, v)
  )
  assert (ref >= 0).mean() > 0.3 and (ref < 0).mean() > 0.05  # hits and misses both present
  np.testing.assert_allclose(got, ref, atol=1e-5)
  # three levels of tiny batches (5 rays to 4 iterations, 3 to 9, 2 to the end): every ray
  # passes through several levels and many batches of each
  tiers = ((5, 4), (3, 9), (2, None))
  got = np.asarray(
      jax.jit(
          lambda o, v: ray_reference.cast_rays_compact(
              rough, b, o, v, 0.3, 8.0, first_iters=2, levels=tiers
          )
      )(o, v)
  )
  np.testing.assert_allclose(got, ref, atol=1e-5)
  with pytest.raises(ValueError, match="batch"):
    ray_reference.cast_rays_compact(rough, b, o, v, batch=-1)
  with pytest.raises(ValueError, match="without a cap"):
    ray_reference.cast_rays_compact(rough, b, o, v, levels=((5, 4),))
  with pytest.raises(ValueError, match="caps must grow"):
    ray_reference.cast_rays_compact(rough, b, o, v, first_iters=8, levels=((5, 4), (2, None)))


def _wall_rays():
  """Rays that start just outside the field's side walls, 0.5 mm and 5 cm below and above
  the walls' floor, and at the surface's height: along -x / +x / -y and slightly inclined."""
  floor = CFG.z_min - CFG.base_depth
  sx, sy = CFG.size
  o, v = [], []
  for dz in (-0.05, -5e-4, 5e-4, 0.05, 0.5 - floor, 1.0 - floor):
    for y in (-1.5, 0.05, 1.2):
      for dv in ((-1.0, 0.0, 0.0), (-1.0, 0.1, 0.02), (-1.0, -0.05, -0.02)):
        o.append((sx + 0.1, y, floor + dz))
        v.append(dv)
        o.append((-sx - 0.1, y, floor + dz))
        v.append((-dv[0], dv[1], dv[2]))
      o.append((0.3 * y, sy + 0.1, floor + dz))
      v.append((0.0, -1.0, 0.01))
  v = np.asarray(v, np.float64)
  return np.asarray(o, np.float32), (v / np.linalg.norm(v, axis=1, keepdims=True)).astype(
      np.float32
  )


@pytest.mark.parametrize("field", ["zero", "rough"])
def test_rays_outside_the_side_walls_match_mj_ray(caster, field):
  # e.g. a ray from (sx + 0.1, y, floor - 0.5 mm) along -x passes under the wall (mj_ray: miss)
  hf = terrain.HeightField(jnp.zeros(SHAPE), CFG.size, CFG.cell) if field == "zero" else _terrain(3)
  m = scene.build_scene(CFG, hf).mj_model
  d = mujoco.MjData(m)
  mujoco.mj_forward(m, d)
  o, v = _wall_rays()
  t = np.asarray(caster(hf, o, v))
  gg, gid = np.array([1, 0, 0, 0, 0, 0], np.uint8), np.zeros(1, np.int32)
  ref = np.array(
      [
          mujoco.mj_ray(m, d, o[i].astype(np.float64), v[i].astype(np.float64), gg, 1, -1, gid)
          for i in range(len(o))
      ]
  )
  floor = CFG.z_min - CFG.base_depth
  level_below = (o[:, 2] < floor) & (v[:, 2] <= 0)
  assert np.all(ref[level_below] < 0)  # under the walls, level or sinking: MuJoCo's rays miss
  assert np.any(ref[(o[:, 2] < floor - 0.01) & (v[:, 2] > 0)] > 0)  # some rise into the bottom face
  assert np.sum(ref >= 0) >= len(o) // 3
  np.testing.assert_array_equal(t >= 0, ref >= 0)
  both = (t >= 0) & (ref >= 0)
  assert np.abs(t[both] - ref[both]).max() < 1e-3
