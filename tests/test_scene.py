import dataclasses
import types

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from superedge_jax.sim import scene as sim_scene
from superedge_jax.sim import terrain
from superedge_jax.sim.locomotion.env import EnvConfig
from superedge_jax.sim.scene import anymal_c

CFG = sim_scene.SceneConfig(size=(4.0, 4.0), cell=0.1, z_min=-0.5, z_max=1.0)
SUB = 25  # substeps per compiled call (0.1 s)


@pytest.fixture(scope="module")
def scene():
  return sim_scene.build_scene(CFG)


@pytest.fixture(scope="module")
def step(scene):
  return jax.jit(sim_scene.batched_step(scene, SUB))


def _terrains():
  flat = jnp.zeros(terrain.grid_shape(CFG.size, CFG.cell))
  mild = terrain.generate(
      "fractal",
      jax.random.key(0),
      0.25,
      flat.shape,
      CFG.size,
      CFG.cell,
      {"start_radius": 0.0, "max_amplitude": 0.35, "base_wavelength": 4.0, "persistence": 0.5},
  )  # 8.75 cm on 4 m hills: mild
  return flat, mild


def _run(step, scene, heights, seconds, z0=None):
  hd = jnp.stack([sim_scene.hfield_data(h, CFG) for h in heights])
  d = sim_scene.standing_data(scene)
  d = jax.tree.map(lambda x: jnp.stack([x] * len(heights)), d)
  if z0 is not None:
    d = d.replace(qpos=d.qpos.at[:, 2].set(jnp.asarray(z0)))
  traj = []
  for _ in range(int(round(seconds / (SUB * CFG.timestep)))):
    d = step(hd, d)
    traj.append(np.asarray(d.qpos))
  return d, np.stack(traj)


def _c_settled_height():
  m = sim_scene.build_scene(CFG).mj_model
  d = mujoco.MjData(m)
  mujoco.mj_resetDataKeyframe(m, d, 0)
  for _ in range(750):
    mujoco.mj_step(m, d)
  return d.qpos[2]


def test_model_matches_physical_facts(scene):
  m = scene.mj_model
  assert abs(m.body_mass.sum() - 44.97) < 0.05
  assert m.nu == 12 and m.nq == 19
  np.testing.assert_allclose(m.actuator_gainprm[:, 0], 100.0)
  np.testing.assert_allclose(m.site_pos[scene.lidar_site], anymal_c.LIDAR_SITE)
  for g in scene.foot_geoms:
    assert m.geom_size[g, 0] == pytest.approx(0.03)
    assert m.geom_friction[g, 0] == pytest.approx(0.8)


@pytest.mark.slow
def test_stands_on_flat_and_mild_terrain(step, scene):
  flat, mild = _terrains()
  d, traj = _run(step, scene, [flat, mild], 2.0)
  assert np.all(np.isfinite(traj))
  settled_c = _c_settled_height()
  assert abs(settled_c - anymal_c.SETTLED_BASE_HEIGHT) < anymal_c.SETTLED_TOLERANCE, settled_c
  for i, h in enumerate([flat, mild]):
    hf = terrain.HeightField(h, CFG.size, CFG.cell)
    feet = np.asarray(d.geom_xpos[i])[list(scene.foot_geoms)]
    ground = np.mean([float(terrain.height_at(hf, fx, fy)) for fx, fy, _ in feet])  # support height
    height = traj[-1, i, 2] - ground
    # upright: base z axis close to world z
    w, x, y, z = traj[-1, i, 3:7]
    up_z = 1 - 2 * (x * x + y * y)
    assert up_z > 0.98
    assert abs(height - settled_c) < 0.03, (i, height, settled_c)
    assert np.ptp(traj[-5:, i, 2]) < 0.01  # settled, no oscillation


def test_per_env_terrain_in_one_batched_step(step, scene):
  flat, _ = _terrains()
  x, y = terrain.grid_xy(flat.shape, CFG.size, CFG.cell)
  plateau = jnp.where((jnp.abs(x) < 1.0) & (jnp.abs(y) < 1.0), 0.3, 0.0)
  z0 = anymal_c.STANDING_HEIGHT + 0.35
  _, traj = _run(step, scene, [flat, plateau], 1.5, z0=[z0, z0])
  assert np.all(np.isfinite(traj))
  diff = traj[-1, 1, 2] - traj[-1, 0, 2]
  assert abs(diff - 0.3) < 0.03, diff


def test_mjx_matches_mujoco_c_open_loop(step, scene):
  _, mild = _terrains()
  t = np.arange(10) * SUB * CFG.timestep
  # Open loop: standing targets from the keyframe, MJX and C from the same state.
  hd = jnp.stack([sim_scene.hfield_data(mild, CFG)] * 2)
  d = sim_scene.standing_data(scene)
  d = jax.tree.map(lambda x: jnp.stack([x] * 2), d)
  m = sim_scene.build_scene(CFG, terrain.HeightField(mild, CFG.size, CFG.cell)).mj_model
  dc = mujoco.MjData(m)
  mujoco.mj_resetDataKeyframe(m, dc, 0)
  errs = []
  for _ in t:
    d = step(hd, d)
    for _ in range(SUB):
      mujoco.mj_step(m, dc)
    errs.append(np.abs(np.asarray(d.qpos[0, :3]) - dc.qpos[:3]).max())
  # Base position agrees within 5 mm over 1 s of contact-rich settling (solvers differ in
  # contact generation for height fields, so exact agreement is not expected).
  assert max(errs) < 0.005, errs
  joint_err = np.abs(np.asarray(d.qpos[0, 7:]) - dc.qpos[7:]).max()
  assert joint_err < 0.02, joint_err


def test_backend_is_a_config_value_and_the_jax_path_keeps_its_results(scene):
  """``SceneConfig.backend='jax'`` named explicitly builds the default scene's very model;
  an unknown backend, a backend that cannot be loaded and per-env terrain under Warp (which
  MJX would silently replace by env 0's) each raise one ValueError naming the key."""
  flat, _ = _terrains()
  named = sim_scene.build_scene(dataclasses.replace(CFG, backend="jax"))
  assert named.mjx_model.impl == scene.mjx_model.impl == mjx.Impl.JAX
  # the same model: one tree structure (static fields included, or tree.map raises) and every
  # leaf equal, so every step of it is the default scene's, bit for bit
  same = jax.tree.map(
      lambda a, b: bool(np.array_equal(np.asarray(a), np.asarray(b))),
      named.mjx_model,
      scene.mjx_model,
  )
  assert all(jax.tree.leaves(same))
  with pytest.raises(
      ValueError, match=r"scene backend must be one of \['jax', 'warp'\], got 'cuda'"
  ):
    sim_scene.build_scene(dataclasses.replace(CFG, backend="cuda"))
  try:
    import warp  # noqa: F401
  except ImportError:  # this machine: the Warp backend needs warp-lang, and says so
    with pytest.raises(ValueError, match="scene backend='warp' cannot be used here"):
      sim_scene.build_scene(dataclasses.replace(CFG, backend="warp"))
  fake_warp = types.SimpleNamespace(impl=mjx.Impl.WARP)  # what with_terrain reads of a Warp model
  with pytest.raises(ValueError, match="backend='warp' does not take per-env terrain"):
    sim_scene.with_terrain(fake_warp, sim_scene.hfield_data(flat, CFG))


def test_heights_outside_scene_range_rejected():
  flat, _ = _terrains()
  with pytest.raises(ValueError, match="outside the scene range"):
    sim_scene.check_heights(flat + 5.0, CFG)
  with pytest.raises(ValueError, match="outside the scene range"):
    sim_scene.check_distribution(
        terrain.load_distribution("train"), sim_scene.SceneConfig(z_max=0.5)
    )
  # a scene widened to a distribution's bounds holds it, and a wide enough one is kept as it is
  deep = terrain.distribution_from_dict(
      {
          "name": "deep",
          "size": [10, 10],
          "cell": 0.1,
          "components": [{"family": "slopes", "params": {"down": 1}}],
      }
  )
  with pytest.raises(ValueError, match="outside the scene range"):
    sim_scene.check_distribution(deep, sim_scene.SceneConfig())
  wide = sim_scene.widened(sim_scene.SceneConfig(), *deep.height_bounds())
  sim_scene.check_distribution(deep, wide)
  assert (wide.z_min, wide.z_max) == (deep.height_bounds()[0], 2.5) and wide.z_min < -2
  assert sim_scene.widened(sim_scene.SceneConfig(), -0.5, 1.0) == sim_scene.SceneConfig()


def test_feet_only_collision_matches_full_model_until_the_fall_rule_fires():
  """The policy trains on the feet-only model; it must move exactly like the full one until
  a base or knee sphere comes within the fall rule's 2 cm margin (the episode's end)."""
  _, mild = _terrains()
  models = []
  for body in (True, False):
    sc = sim_scene.build_scene(
        dataclasses.replace(CFG, body_collision=body), terrain.HeightField(mild, CFG.size, CFG.cell)
    )
    models.append((sc, sc.mj_model))
  (full_sc, full), (_, feet) = models
  body_geoms = list(full_sc.base_geoms) + list(full_sc.knee_geoms)
  assert np.all(feet.geom_contype[body_geoms] == 0) and np.all(full.geom_contype[body_geoms] == 1)
  assert np.all(feet.geom_contype[list(full_sc.foot_geoms)] == 1)
  fold = np.array([0, 1, -1, 0, 1, -1, 0, -1, 1, 0, -1, 1]) * 3.0  # folds the legs: belly-flop
  radii = full.geom_size[body_geoms, 0]
  hf = terrain.HeightField(mild, CFG.size, CFG.cell)
  ds = [mujoco.MjData(m) for m in (full, feet)]
  for d, m in zip(ds, (full, feet)):
    mujoco.mj_resetDataKeyframe(m, d, 0)
    d.qpos[2] += float(terrain.height_at(hf, 0.0, 0.0))
  fired = None
  for i in range(400):
    t = i * CFG.timestep
    ctrl = (
        np.asarray(anymal_c.STANDING_JOINTS)
        + 0.3 * np.sin(2 * np.pi * 2 * t + np.arange(12))
        + fold * min(t, 1.0)
    )
    for d, m in zip(ds, (full, feet)):
      d.ctrl[:] = ctrl
      mujoco.mj_step(m, d)
    centres = ds[0].geom_xpos[body_geoms]
    ground = np.array([float(terrain.height_at(hf, x, y)) for x, y, _ in centres])
    if np.min(centres[:, 2] - ground - radii) < 0.02:
      fired = i
      break
    np.testing.assert_allclose(ds[1].qpos, ds[0].qpos, atol=1e-6)
  assert fired is not None  # the scripted collapse does reach the fall rule


# The last finite state of a rollout that blew up in a CPU collection (cpu_demo preset, seed
# 0, chunk 0, env 12, t = 5.2 s, robot upright, LF foot 3.6 cm into the terrain) when the
# foot's solimp dmax was 1: MJX's Newton solver returned NaN accelerations from it.
_DEEP_FOOT = {
    "qpos": [
        0.7602664828300476,
        -1.01898193359375,
        0.6043099164962769,
        0.9629434943199158,
        -0.021289488300681114,
        -0.011404203251004219,
        -0.26861971616744995,
        0.018468501046299934,
        0.8709430694580078,
        -0.44900625944137573,
        0.019928447902202606,
        0.6970981955528259,
        -1.0021471977233887,
        0.009093716740608215,
        -0.3899458348751068,
        1.1358083486557007,
        0.17887666821479797,
        -0.4002920389175415,
        0.6511169672012329,
    ],
    "qvel": [
        -0.006407951004803181,
        -0.15267281234264374,
        0.12745751440525055,
        -0.03531254827976227,
        0.97877037525177,
        -0.26617103815078735,
        0.4295603632926941,
        2.7100493907928467,
        -7.04845666885376,
        0.11839291453361511,
        -4.9208574295043945,
        7.303824424743652,
        -3.918635845184326,
        -3.615312337875366,
        -6.7058539390563965,
        -0.4166491627693176,
        0.7919535636901855,
        -2.9496357440948486,
    ],
    "ctrl": [
        -0.18884870409965515,
        0.5340664982795715,
        -1.2301881313323975,
        0.311119019985199,
        0.6471070051193237,
        -0.6725749969482422,
        -0.04003546014428139,
        -0.22060653567314148,
        0.9578956365585327,
        -0.05718463659286499,
        -0.28141140937805176,
        0.7809881567955017,
    ],
    "qacc_warmstart": [
        8.171453475952148,
        -0.022347308695316315,
        -6.560878753662109,
        -8.681015968322754,
        -2.241786479949951,
        -2.782456398010254,
        -55.110599517822266,
        506.2071838378906,
        -420.8491516113281,
        8.362211227416992,
        500.3007507324219,
        -1129.8634033203125,
        43.814788818359375,
        167.8816680908203,
        -1370.1644287109375,
        -69.81029510498047,
        -55.15235137939453,
        191.91146850585938,
    ],
}


_TRAIN_S8 = {
    "name": "train_s8",
    "size": [10.0, 10.0],
    "cell": 0.1,
    "components": [
        {"family": "flat", "weight": 0.5, "difficulty": [0.0, 0.0]},
        {"family": "fractal", "weight": 1.0, "difficulty": [0.0, 1.0]},
        {"family": "bumps", "weight": 1.0, "difficulty": [0.0, 1.0], "params": {"max_radius": 0.6}},
        {"family": "stairs", "weight": 1.0, "difficulty": [0.0, 1.0]},
        {"family": "slopes", "weight": 1.0, "difficulty": [0.0, 1.0], "params": {"period": 6.0}},
        {
            "family": "periodic_bumps",
            "weight": 1.0,
            "difficulty": [0.0, 1.0],
            "params": {"wavelength": 1.2},
        },
        {
            "family": "mixture",
            "weight": 1.0,
            "difficulty": [0.0, 1.0],
            "params": {"families": ["fractal", "bumps", "stairs", "periodic_bumps"], "tiles": 4},
        },
    ],
}


@pytest.mark.slow
def test_deep_foot_contact_steps_finite_and_bounded():
  dist = terrain.distribution_from_dict(
      _TRAIN_S8
  )  # the training distribution on which that state was found
  # that rollout's terrain, by collect.first_terrain's key path (chunk key -> env 12 of 16)
  key = jax.random.split(jax.random.split(jax.random.fold_in(jax.random.key(0), 0), 16)[12], 4)[0]
  hf = terrain.sample_terrain(key, dist).heightfield
  sc = sim_scene.build_scene(
      sim_scene.SceneConfig(size=tuple(dist.size), cell=dist.cell), hf
  )  # C and MJX models on hf
  d = sim_scene.standing_data(sc).replace(
      **{k: jnp.asarray(v, jnp.float32) for k, v in _DEEP_FOOT.items()}
  )
  lf = sc.foot_geoms[0]
  assert sc.mj_model.geom_solimp[lf, 1] < 1.0
  n_sub = EnvConfig().n_substeps
  d2 = jax.jit(lambda m, d: sim_scene.step_n(m, d, n_sub))(sc.mjx_model, d)  # one control step
  assert np.all(np.isfinite(np.asarray(d2.qacc))) and np.all(np.isfinite(np.asarray(d2.qpos)))
  # the foot's constraint stays in the range a float32 Cholesky handles
  assert float(np.max(np.asarray(d2._impl.efc_D))) < 1e5
  # and the step is a plausible one: MuJoCo's C engine from the same state moves the base alike
  dc = mujoco.MjData(sc.mj_model)
  for k, v in _DEEP_FOOT.items():
    getattr(dc, k)[:] = v
  for _ in range(n_sub):
    mujoco.mj_step(sc.mj_model, dc)
  np.testing.assert_allclose(np.asarray(d2.qpos[:3]), dc.qpos[:3], atol=0.01)
