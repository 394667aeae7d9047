import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from superedge_jax.perception import cameras
from superedge_jax.perception import edges
from superedge_jax.perception import lidar as perception_lidar
from superedge_jax.rollout import collect
from superedge_jax.sim import scene
from superedge_jax.sim import terrain

CFG = scene.SceneConfig(size=(3.0, 2.0), cell=0.1, z_min=-1.0, z_max=1.6)
SHAPE = terrain.grid_shape(CFG.size, CFG.cell)
FLOOR = CFG.z_min - CFG.base_depth
# MuJoCo Menagerie anybotics_anymal_c/anymal_c.xml: the four depth-camera geoms (pos, quat w x y z)
MENAGERIE = {
    (0.46165, 0.0, -0.0292): (0.965926, 0.0, 0.258819, 0.0),
    (-0.46165, 0.0, -0.0292): (0.0, -0.258819, 0.0, 0.965926),
    (0.0, 0.07646, 0.02905): (0.683013, -0.183013, 0.183013, 0.683013),
    (0.0, -0.07646, 0.02905): (0.683013, 0.183013, 0.183013, -0.683013),
}


def _rough(seed):
  k1, k2 = jax.random.split(jax.random.key(seed))
  p = {"start_radius": 0.0}
  h = terrain.generate("bumps", k1, 1.0, SHAPE, CFG.size, CFG.cell, p) + terrain.generate(
      "fractal", k2, 1.0, SHAPE, CFG.size, CFG.cell, p
  )
  return terrain.HeightField(h, CFG.size, CFG.cell)


_frame = jax.jit(cameras.frame, static_argnames=("cfg", "floor"))
_scan = jax.jit(perception_lidar.scan, static_argnames=("cfg", "floor"))


def _quat(yaw):
  return jnp.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)], jnp.float32)


def test_mounts_are_the_menagerie_depth_cameras():
  mounts = cameras.MOUNTS["anymal_c"]
  assert len(mounts) == 4
  for x, y, z, yaw, pitch in mounts:
    q = np.array(MENAGERIE[(x, y, z)], np.float64)
    ref = np.zeros(9)
    mujoco.mju_quat2Mat(ref, q / np.linalg.norm(q))
    np.testing.assert_allclose(cameras.mount_rotation(yaw, pitch), ref.reshape(3, 3), atol=1e-5)
  # every camera looks 30 degrees below the horizontal
  _, v, _ = cameras.camera_rays(cameras.CameraConfig(width=1, height=1))
  np.testing.assert_allclose(np.rad2deg(np.arcsin(-v[:, 2])), 30.0, atol=1e-4)


def test_pixel_grid_spans_the_field_of_view():
  cfg = cameras.CameraConfig(width=8, height=5)
  d, cos = cameras.pixel_rays(cfg)
  assert d.shape == (40, 3) and cos.shape == (40,)
  np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-6)
  np.testing.assert_allclose(cos, d[:, 0], atol=1e-6)
  tan_u, tan_v = -d[:, 1] / d[:, 0], -d[:, 2] / d[:, 0]  # image right, image down at unit depth
  th, tv = np.tan(np.deg2rad(87.0 / 2)), np.tan(np.deg2rad(58.0 / 2))
  np.testing.assert_allclose(
      np.sort(np.unique(np.round(tan_u, 6))), th * (2 * np.arange(8) + 1 - 8) / 8, atol=1e-5
  )
  np.testing.assert_allclose(
      np.sort(np.unique(np.round(tan_v, 6))), tv * (2 * np.arange(5) + 1 - 5) / 5, atol=1e-5
  )
  assert tan_u[0] < 0 and tan_v[0] < 0  # row-major from the top-left pixel
  assert cfg.rays_per_frame == 4 * 40


@pytest.mark.parametrize("method", ["pooled", "traverse"])
def test_camera_rays_match_mujoco_mj_ray(method):
  cfg = cameras.CameraConfig(width=24, height=14, max_depth=3.5, method=method)
  gg = np.array([1, 0, 0, 0, 0, 0], np.uint8)
  gid = np.zeros(1, np.int32)
  fields = [_rough(0), _rough(1)]
  poses = [(jnp.array([0.3, -0.2, 0.62]), _quat(0.4)), (jnp.array([-1.0, 0.5, 0.7]), _quat(-2.5))]
  hfs = terrain.HeightField(jnp.stack([f.data for f in fields]), CFG.size, CFG.cell)
  keys = jax.random.split(jax.random.key(0), 2)
  out = jax.jit(lambda k, h, p, q: cameras.frame_batch(k, h, p, q, cfg, FLOOR))(
      keys, hfs, jnp.stack([p for p, _ in poses]), jnp.stack([q for _, q in poses])
  )
  _, _, cos = cameras.camera_rays(cfg)
  n_valid = 0
  for e, hf in enumerate(fields):
    m = scene.build_scene(CFG, hf).mj_model
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    o, v = (np.asarray(a, np.float64) for a in cameras._pose_rays(*poses[e], cfg))
    ref = np.array([mujoco.mj_ray(m, d, o[i], v[i], gg, 1, -1, gid) for i in range(len(o))])
    depth = ref * cos
    expect = (ref >= 0) & (depth >= cfg.min_depth) & (depth <= cfg.max_depth)
    valid = np.asarray(out.valid[e])
    assert (valid == expect).mean() >= 0.998, (valid != expect).sum()
    both = valid & expect
    np.testing.assert_allclose(np.asarray(out.distance[e])[both], ref[both], atol=1e-3)
    np.testing.assert_allclose(
        np.asarray(out.points[e])[both], o[both] + ref[both, None] * v[both], atol=1e-3
    )
    assert (np.asarray(out.distance[e])[~valid] == perception_lidar.MISS).all()
    n_valid += both.sum()
  assert n_valid > 1000


@pytest.mark.slow
def test_cameras_see_the_near_ground_the_lidar_misses():
  # a staged scene: flat ground, a 12 cm block 0.8-1.4 m ahead of a robot standing at the origin
  x, y = terrain.grid_xy(SHAPE, CFG.size, CFG.cell)
  h = jnp.where((x > 0.8) & (x < 1.4) & (jnp.abs(y) < 0.6), 0.12, 0.0)
  hf = terrain.HeightField(h, CFG.size, CFG.cell)
  pos, quat = jnp.array([0.0, 0.0, 0.55]), _quat(0.0)
  lidar = _scan(
      jax.random.key(0),
      hf,
      pos,
      quat,
      perception_lidar.LidarConfig(azimuth_steps=180, max_range=10.0, method="traverse"),
      FLOOR,
  )
  cams = _frame(jax.random.key(0), hf, pos, quat, cameras.CameraConfig(method="traverse"), FLOOR)
  e_cfg = edges.EdgeConfig()
  a, b = jnp.array([0.3, 0.0]), jnp.array([1.8, 0.0])  # the edge ahead
  f_lidar = edges.edge_heightfield(lidar.points, lidar.valid, a, b, pos[2], e_cfg)
  f_cams = edges.edge_heightfield(cams.points, cams.valid, a, b, pos[2], e_cfg)
  # the level lidar's lowest channel meets the ground about 2.2 m ahead: the region's far corner
  assert (np.asarray(f_lidar.counts) > 0).mean() < 0.02
  seen = np.asarray(f_cams.counts) > 0
  assert seen.mean() > 0.3, seen.mean()
  true = np.asarray(edges.true_heightfield(hf, a, b, pos[2], e_cfg))
  obs = np.asarray(f_cams.heights)
  np.testing.assert_allclose(
      obs[seen], true[seen], atol=0.07
  )  # the block's top and the floor, binned
  assert (np.abs(obs[seen] - (0.12 - 0.55)) < 0.02).sum() > 10  # block-top cells observed
  # the rear camera sees the ground behind, the side cameras beside
  pts = np.asarray(cams.points)[np.asarray(cams.valid)]
  assert (
      (pts[:, 0] < -0.5).sum() > 100
      and (pts[:, 1] > 0.5).sum() > 100
      and (pts[:, 1] < -0.5).sum() > 100
  )


def test_depth_limits_noise_and_dropout():
  hf = terrain.HeightField(jnp.zeros(SHAPE), CFG.size, CFG.cell)
  pos, quat = jnp.array([0.0, 0.0, 0.5]), _quat(0.0)
  base = cameras.CameraConfig(
      mounts="anymal_c_front", width=40, height=30, max_depth=5.0, method="traverse"
  )
  clean = _frame(jax.random.key(3), hf, pos, quat, base, FLOOR)
  near = _frame(jax.random.key(3), hf, pos, quat, dataclasses.replace(base, max_depth=1.0), FLOOR)
  _, _, cos = cameras.camera_rays(base)
  depth = np.where(np.asarray(clean.valid), np.asarray(clean.distance) * cos, np.nan)
  assert np.nanmax(depth) > 1.5
  assert (np.asarray(near.valid) == (np.asarray(clean.valid) & (depth <= 1.0))).all()
  noisy = _frame(
      jax.random.key(3),
      hf,
      pos,
      quat,
      dataclasses.replace(base, depth_noise=0.01, dropout=0.25),
      FLOOR,
  )
  both = np.asarray(noisy.valid & clean.valid)
  frac = np.asarray(noisy.valid).sum() / np.asarray(clean.valid).sum()
  assert 0.65 < frac < 0.85, frac
  err = (np.asarray(noisy.distance) - np.asarray(clean.distance))[both] * cos[both]
  z = depth[both]
  lo, hi = err[z < 1.0] / z[z < 1.0] ** 2, err[z > 2.0] / z[z > 2.0] ** 2
  for r in (lo, hi):  # the depth error's std is depth_noise * depth^2 at every depth
    assert 0.008 < r.std() < 0.012, r.std()


def test_config_errors_name_the_key():
  with pytest.raises(ValueError, match=r"cameras.mounts.*anymal_c.*'rear'"):
    cameras.CameraConfig(mounts="rear").validate()
  with pytest.raises(ValueError, match="cameras.width"):
    cameras.CameraConfig(width=0).validate()
  with pytest.raises(ValueError, match="min_depth < max_depth"):
    cameras.CameraConfig(min_depth=3.0, max_depth=2.0).validate()
  with pytest.raises(ValueError, match=r"collect.sensors.*\('lidar', 'cameras', 'both'\).*'radar'"):
    collect.CollectConfig(sensors="radar").validate()
  with pytest.raises(ValueError, match="cameras.every=3 must divide"):
    collect.config_from_dict({"collect": {}, "cameras": {"every": 3}}).validate()
  with pytest.raises(ValueError, match="unknown config key cameras.fov"):
    collect.config_from_dict({"collect": {}, "cameras": {"fov": 3}})


@pytest.mark.slow
def test_scan_all_writes_the_chosen_sensors_into_memory():
  from superedge_jax.rollout import loop
  from superedge_jax.rollout.env import RolloutEnv
  from superedge_jax.sim.locomotion import policy_by_name

  base = collect.config_from_dict(
      {
          "collect": {"num_envs": 2, "lidar_every": 25, "control_per_replan": 50},
          "lidar": {"azimuth_steps": 60, "method": "traverse"},
          "cameras": {"width": 8, "height": 6, "method": "traverse"},
          "memory": {"capacity": 8192},
      }
  )
  dist = terrain.load_distribution("train")
  counts = {}
  for sensors, every in (("both", 2), ("cameras", 1)):
    cfg = dataclasses.replace(
        base, sensors=sensors, cameras=dataclasses.replace(base.cameras, every=every)
    ).validate()
    env = RolloutEnv.create(policy_by_name("zero"), cfg, dist, scene.scene_config_for(dist))
    s = jax.vmap(lambda k: env.reset(k, 0)[0])(jax.random.split(jax.random.key(0), 2))
    step = jax.jit(lambda x, j, env=env: loop.scan_all(env, x, j))
    counts[sensors] = [np.asarray(step(s, j).memory.count) for j in (0, 1)]
  # the same envs' returns, cast here (no noise or dropout: the keys do not matter)
  hfs = jax.vmap(env.terrain_of)(s)
  pos, quat, keys = s.data.qpos[:, :3], s.data.qpos[:, 3:7], jax.random.split(jax.random.key(1), 2)
  lid = np.asarray(
      jax.jit(lambda *a: perception_lidar.scan_batch(*a, base.lidar, env.floor))(
          keys, hfs, pos, quat
      ).valid.sum(1)
  )
  cam = np.asarray(
      jax.jit(lambda *a: cameras.frame_batch(*a, base.cameras, env.floor))(
          keys, hfs, pos, quat
      ).valid.sum(1)
  )
  assert (lid > 0).all() and (cam > 0).all()
  np.testing.assert_array_equal(
      counts["both"][0], lid + cam
  )  # the lidar's points and the cameras', one memory
  np.testing.assert_array_equal(
      counts["both"][1], lid
  )  # cameras every second scan period: none at j = 1
  np.testing.assert_array_equal(counts["cameras"][0], cam)
  np.testing.assert_array_equal(counts["cameras"][1], cam)
