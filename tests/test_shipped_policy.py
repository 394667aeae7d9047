"""The locomotion policy shipped in the package: it loads without the training
code, walks on flat ground under a forward command and stands still under a zero command.
MJX on CPU, one compiled rollout of 4 s shared by the tests."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from superedge_jax.sim import scene as sim_scene
from superedge_jax.sim.locomotion import env as locomotion_env
from superedge_jax.sim.locomotion import load_policy
from superedge_jax.sim.locomotion.evaluation import command_rollout
from superedge_jax.sim.locomotion.policy_io import SHIPPED

SECONDS = 4.0


@pytest.fixture(scope="module")
def shipped():
  return load_policy()


@pytest.fixture(scope="module")
def rollouts(shipped):
  policy, _ = shipped
  scene = sim_scene.build_scene(sim_scene.SceneConfig(size=(6.0, 6.0)))
  env = locomotion_env.AnymalJoystick(scene)
  hdata = scene.mjx_model.hfield_data  # the scene's default: flat ground at z = 0
  steps = int(round(SECONDS / (env.cfg.n_substeps * scene.cfg.timestep)))
  commands = jnp.array([[0.8, 0.0, 0.0], [0.0, 0.0, 0.0]], jnp.float32)
  run = jax.jit(
      jax.vmap(lambda c, k: command_rollout(env, policy, hdata, c, jnp.float32(0.0), k, steps, 50))
  )
  r = run(commands, jax.random.split(jax.random.key(0), 2))
  start = np.asarray(scene.qpos_standing[:2])
  moved = np.asarray(r.xy) - start
  # forward progress (integrated base-frame speed) agrees with the displacement of a straight walk
  assert abs(float(r.progress[0]) - moved[0, 0]) < 0.15 * max(moved[0, 0], 1.0), (r.progress, moved)
  return np.asarray(r.fell), np.asarray(r.err), moved


def test_shipped_policy_loads_and_is_jittable(shipped):
  policy, meta = shipped
  assert SHIPPED.exists() and SHIPPED.stat().st_size < 5_000_000
  assert (
      meta["observation_size"] == locomotion_env.OBS_SIZE
      and meta["action_size"] == locomotion_env.ACT_SIZE
  )
  assert meta["trained_steps"] > 0
  act = jax.jit(jax.vmap(policy))(jnp.zeros((3, locomotion_env.OBS_SIZE)))
  assert act.shape == (3, locomotion_env.ACT_SIZE) and bool(jnp.all(jnp.isfinite(act)))


@pytest.mark.slow
def test_walks_two_metres_in_four_seconds_at_0_8_m_s(rollouts):
  fell, err, moved = rollouts
  assert not fell[0]
  assert moved[0, 0] >= 2.0, f"walked only {moved[0]} m in {SECONDS} s"
  assert abs(moved[0, 1]) < 0.5 * moved[0, 0]


def test_stands_still_under_a_zero_command(rollouts):
  fell, _, moved = rollouts
  assert not fell[1]
  assert np.linalg.norm(moved[1]) < 0.3, f"drifted {moved[1]} m"


@pytest.mark.slow
def test_evaluation_table_counts_a_robot_that_stands_still_as_stalled():
  """A policy that only holds the standing pose does not fall on flat ground and makes no
  forward progress, so every episode commanded forward is a stall and none is a fall. Evaluated
  as a distribution's components (flat, and shallow dents named apart), whose weighted row is
  the weight-averaged component rows."""
  from superedge_jax.sim import terrain
  from superedge_jax.sim.locomotion.evaluation import EvalConfig, distribution_components, evaluate_policy

  train = distribution_components(terrain.load_distribution("train"))
  assert [c[0] for c in train] == list(terrain.load_distribution("train").family_names)
  assert ("fractal_crest", "fractal", {"crest": 0.5, "start_blend": 1.5}, 0.5) in train
  comps = (("flat", "flat", {}, 1.0), ("dents", "bumps", {"down": 1}, 3.0))
  cfg = EvalConfig(
      components=comps,
      difficulties=(0.1,),
      envs_per_cell=3,
      seconds=0.6,
      half_extent=4.0,
      warmup_s=0.2,
      min_speed=0.5,
      stall_min_speed=0.3,
  )
  rows = evaluate_policy(
      lambda obs: jnp.zeros(locomotion_env.ACT_SIZE) * obs[0], cfg, log=lambda *a: None
  )
  assert [r["component"] for r in rows] == ["flat", "dents", "weighted"]
  assert rows[1]["family"] == "bumps" and rows[2]["episodes"] == 6 and rows[0]["episodes"] == 3
  assert (
      rows[0]["fall_rate"] == 0.0
      and rows[0]["stall_rate"] == 1.0
      and rows[0]["failure_rate"] == 1.0
  )
  for k in ("fall_rate", "stall_rate", "forward_speed_error"):
    assert rows[2][k] == pytest.approx((rows[0][k] + 3 * rows[1][k]) / 4)
  for bad, match in (
      ((comps[0], comps[0]), "distinct names"),
      (((*comps[0][:3], 0.0),), "weights must be > 0"),
  ):
    with pytest.raises(ValueError, match=match):
      evaluate_policy(lambda obs: obs, EvalConfig(components=bad))
  with pytest.raises(ValueError, match="not both"):
    evaluate_policy(lambda obs: obs, EvalConfig(components=comps, family_params={"flat": {}}))
  with pytest.raises(ValueError, match="stall_fraction"):
    evaluate_policy(lambda obs: obs, EvalConfig(stall_fraction=1.5))
