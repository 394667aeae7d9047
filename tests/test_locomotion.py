import functools

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from superedge_jax.sim import scene as sim_scene
from superedge_jax.sim import terrain
from superedge_jax.sim.locomotion import env as locomotion_env
from superedge_jax.sim.locomotion import fall
from superedge_jax.sim.locomotion import policy_io

CFG = sim_scene.SceneConfig(size=(4.0, 4.0), cell=0.1, z_min=-0.5, z_max=1.0)


@pytest.fixture(scope="module")
def scene():
  return sim_scene.build_scene(CFG)


def _fall_inputs(scene, qpos, hf):
  m = scene.mj_model
  d = mujoco.MjData(m)
  d.qpos[:] = qpos
  mujoco.mj_kinematics(m, d)
  b, k = list(scene.base_geoms), list(scene.knee_geoms)
  return (
      hf,
      jnp.asarray(d.qpos[3:7]),
      jnp.asarray(d.geom_xpos[b]),
      jnp.asarray(m.geom_size[b, 0]),
      jnp.asarray(d.geom_xpos[k]),
      jnp.asarray(m.geom_size[k, 0]),
  )


def test_fall_rule_fires_on_back_not_standing(scene):
  flat = terrain.HeightField(jnp.zeros(terrain.grid_shape(CFG.size, CFG.cell)), CFG.size, CFG.cell)
  standing = scene.qpos_standing.copy()
  standing[2] = 0.517  # settled height
  assert not bool(fall.fell(*_fall_inputs(scene, standing, flat)))
  on_back = standing.copy()
  on_back[2] = 0.12
  on_back[3:7] = [0.0, 1.0, 0.0, 0.0]  # rolled 180 degrees about x
  assert bool(fall.fell(*_fall_inputs(scene, on_back, flat)))
  # belly on the ground while still level: body contact fires even without tilt
  belly = standing.copy()
  belly[2] = 0.09
  assert bool(fall.fell(*_fall_inputs(scene, belly, flat)))
  # tilted past 60 degrees but high above ground: tilt fires
  tilted = standing.copy()
  tilted[2] = 2.0
  a = np.deg2rad(70) / 2
  tilted[3:7] = [np.cos(a), np.sin(a), 0, 0]
  assert bool(fall.fell(*_fall_inputs(scene, tilted, flat)))


@pytest.mark.slow
def test_env_reset_step_through_brax_wrappers(scene):
  from brax.envs.wrappers import training

  dist = terrain.distribution_from_dict(
      {
          "name": "t",
          "size": list(CFG.size),
          "cell": CFG.cell,
          "components": [
              {"family": "flat"},
              {"family": "bumps", "difficulty": [0.5, 0.5], "params": {"max_height": 0.2}},
          ],
      }
  )
  env = locomotion_env.AnymalJoystick(scene, locomotion_env.EnvConfig(spawn_range=1.0), dist=dist)
  rand = functools.partial(
      locomotion_env.randomize, scene=scene, rng=jax.random.split(jax.random.PRNGKey(0), 3)
  )
  wenv = training.wrap(env, episode_length=50, action_repeat=1, randomization_fn=rand)
  state = jax.jit(wenv.reset)(jax.random.split(jax.random.PRNGKey(1), 3))
  assert state.obs["state"].shape == (3, locomotion_env.OBS_SIZE)  # the policy's input
  assert state.obs["privileged_state"].shape == (3, locomotion_env.PRIVILEGED_SIZE)  # the critic's
  step = jax.jit(wenv.step)
  for _ in range(10):
    state = step(state, jnp.zeros((3, locomotion_env.ACT_SIZE)))
  assert all(np.all(np.isfinite(np.asarray(o))) for o in state.obs.values())
  # the critic's copy is the policy's without noise, then what the robot cannot sense
  clean = np.asarray(state.obs["privileged_state"][:, : locomotion_env.OBS_SIZE])
  assert 0 < np.abs(np.asarray(state.obs["state"]) - clean).max() <= env.cfg.obs_noise + 1e-6
  height = np.asarray(state.obs["privileged_state"][:, locomotion_env.OBS_SIZE + 3])
  assert np.all((height > 0.3) & (height < 0.8)), height  # the standing base above its ground
  assert np.all(np.asarray(state.done) == 0)  # standing still on mild ground does not fall
  # each env walks on its own terrain, drawn at reset and carried in the state
  hd = np.asarray(state.info["hdata"])
  assert hd.shape == (3, scene.mj_model.hfield_data.size) and len({h.tobytes() for h in hd}) > 1
  # the commands include the sampled ranges
  cmd = np.asarray(jax.vmap(env.sample_command)(jax.random.split(jax.random.key(0), 500)))
  assert (cmd[:, 0] >= -0.6).all() and (cmd[:, 0] <= 1.0).all()
  assert (np.abs(cmd).sum(1) == 0).mean() > 0.03  # a share of zero commands
  assert ((cmd[:, :2] == 0).all(1) & (cmd[:, 2] != 0)).mean() > 0.03  # and of turn-only commands


def test_policy_save_load_round_trip(tmp_path):
  from brax.training import acme
  from brax.training.acme import running_statistics

  meta = {
      "observation_size": locomotion_env.OBS_SIZE,
      "action_size": locomotion_env.ACT_SIZE,
      "policy_hidden_layer_sizes": [16, 16],
      "value_hidden_layer_sizes": [16],
  }
  nets, _, pol = policy_io._templates(meta)
  norm = running_statistics.init_state(
      acme.specs.Array((locomotion_env.OBS_SIZE,), jnp.dtype("float32"))
  )
  norm = running_statistics.update(
      norm, jax.random.normal(jax.random.key(0), (64, locomotion_env.OBS_SIZE))
  )
  path = policy_io.save_policy(tmp_path / "p.npz", norm, pol, meta)
  policy, meta2 = policy_io.load_policy(path)
  assert meta2 == meta
  obs = jax.random.normal(jax.random.key(1), (5, locomotion_env.OBS_SIZE))
  act = jax.jit(policy)(obs)
  assert act.shape == (5, locomotion_env.ACT_SIZE) and np.all(np.abs(np.asarray(act)) <= 1.0)
  from brax.training.agents.ppo import networks as ppo_networks

  ref, _ = ppo_networks.make_inference_fn(nets)((norm, pol), deterministic=True)(
      obs, jax.random.PRNGKey(0)
  )
  np.testing.assert_allclose(np.asarray(act), np.asarray(ref), atol=1e-6)
  # the same contents (here under another name): the same function (its collectors' programs
  # are reused), a fresh meta; the file written again with other weights: a new function
  copy = tmp_path / "copy.npz"
  copy.write_bytes(path.read_bytes())
  again, meta3 = policy_io.load_policy(copy)
  assert again is policy and meta3 == meta and meta3 is not meta2
  pol2 = jax.tree.map(lambda x: x + 0.5, pol)
  policy_io.save_policy(tmp_path / "p.npz", norm, pol2, meta)
  other, _ = policy_io.load_policy(path)
  assert other is not policy and not np.allclose(np.asarray(other(obs)), np.asarray(act))
  (tmp_path / "bad.npz").write_bytes(b"garbage")
  with pytest.raises(ValueError, match="bad.npz"):
    policy_io.load_policy(tmp_path / "bad.npz")


def test_exported_policy_of_an_asymmetric_critic_matches_brax(tmp_path):
  """Trained with a dict observation (policy "state", critic "privileged_state"), the
  exported file holds the policy's normaliser only and acts as Brax's policy on the dict."""
  from brax.training import acme
  from brax.training.acme import running_statistics
  from brax.training.agents.ppo import networks as ppo_networks

  sizes = {
      "state": (locomotion_env.OBS_SIZE,),
      "privileged_state": (locomotion_env.PRIVILEGED_SIZE,),
  }
  nets = ppo_networks.make_ppo_networks(
      sizes,
      locomotion_env.ACT_SIZE,
      preprocess_observations_fn=running_statistics.normalize,
      policy_hidden_layer_sizes=(16, 16),
      value_hidden_layer_sizes=(16,),
      policy_obs_key="state",
      value_obs_key="privileged_state",
  )
  spec = {k: acme.specs.Array(v, jnp.dtype("float32")) for k, v in sizes.items()}
  norm = running_statistics.init_state(spec)
  batch = {
      k: 3.0 + 2.0 * jax.random.normal(jax.random.key(i), (64,) + v)
      for i, (k, v) in enumerate(sizes.items())
  }
  norm = running_statistics.update(norm, batch)
  pol = nets.policy_network.init(jax.random.PRNGKey(0))
  obs = {
      k: jax.random.normal(jax.random.key(7 + i), (5,) + v)
      for i, (k, v) in enumerate(sizes.items())
  }
  ref, _ = ppo_networks.make_inference_fn(nets)((norm, pol), deterministic=True)(
      obs, jax.random.PRNGKey(0)
  )
  meta = {
      "observation_size": locomotion_env.OBS_SIZE,
      "action_size": locomotion_env.ACT_SIZE,
      "policy_hidden_layer_sizes": [16, 16],
      "value_hidden_layer_sizes": [16],
  }
  path = policy_io.save_policy(tmp_path / "p.npz", policy_io.policy_normalizer(norm), pol, meta)
  with np.load(path) as z:
    assert not any("privileged" in k for k in z.files)
  policy, _ = policy_io.load_policy(path)
  np.testing.assert_allclose(np.asarray(jax.jit(policy)(obs["state"])), np.asarray(ref), atol=1e-6)


def test_latest_checkpoint_adds_run_offsets(tmp_path):
  from superedge_jax.sim.locomotion.training import latest_checkpoint

  assert latest_checkpoint(tmp_path / "none") == (None, 0)
  (tmp_path / "run_000000000000" / "000000002048").mkdir(parents=True)
  (tmp_path / "run_000000000000" / "000000001024").mkdir(parents=True)
  (tmp_path / "run_000000002048" / "000000003000").mkdir(parents=True)
  path, steps = latest_checkpoint(tmp_path)
  assert steps == 5048 and path == tmp_path / "run_000000002048" / "000000003000"


def test_pack_keeps_the_newest_checkpoint_and_the_logs(tmp_path, monkeypatch):
  import tarfile
  from superedge_jax.sim.locomotion.training import pack

  monkeypatch.chdir(tmp_path)  # the tar holds paths relative to the working directory
  w = tmp_path / "loc"
  for d in (
      "checkpoints/run_000000000000/000000001024",
      "checkpoints/run_000000001024/000000002000",
  ):
    (w / d).mkdir(parents=True)
    (w / d / "state").write_text("x")
  (w / "learning_curve.csv").write_text("step,reward\n")
  msg = pack("loc", "loc.tar")
  assert "3024 steps" in msg
  with tarfile.open("loc.tar") as t:
    names = set(t.getnames())
  assert (
      "loc/learning_curve.csv" in names
      and "loc/checkpoints/run_000000001024/000000002000/state" in names
  )
  assert not any("000000001024/state" in n and "run_000000000000" in n for n in names)
  with pytest.raises(FileNotFoundError, match="config.workdir"):
    pack("nothere", "x.tar")


def test_the_eval_policy_config_is_eval_configs_defaults():
  from superedge_jax.sim.locomotion import evaluation

  c = evaluation.get_config()
  assert evaluation.config_from_dict(c) == evaluation.EvalConfig(family_params={})
  c.difficulties, c.params = "0.5,1", '{"bumps": {"max_height": 0.7}}'
  got = evaluation.config_from_dict(c)
  assert got.difficulties == (0.5, 1.0) and got.family_params == {"bumps": {"max_height": 0.7}}
  c.distribution = "train"  # a distribution's components bring their own params
  with pytest.raises(ValueError, match="config.distribution takes its components"):
    evaluation.config_from_dict(c)
  c.params = "{"
  with pytest.raises(ValueError, match="config.params is not JSON"):
    evaluation.config_from_dict(c)
  c.params = "{}"
  assert len(evaluation.config_from_dict(c).components) == len(
      evaluation.sim_terrain.load_distribution("train").components
  )
