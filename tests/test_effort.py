"""The effort measures (mechanical power, speed-tracking error) against MuJoCo's C engine,
and the edges' energy and tracking error against a NumPy reference over the samples."""

import pytest
import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from superedge_jax.sim import effort
from superedge_jax.sim import scene
from superedge_jax.perception.edges import EdgeConfig, edge_effort, edge_traversal_cost
from superedge_jax.sim.scene import anymal_c


@pytest.mark.slow
def test_power_and_tracking_error_match_the_c_engine():
  sc = scene.build_scene(scene.SceneConfig(size=(4.0, 4.0), cell=0.1, z_min=-0.5, z_max=1.0))
  m = sc.mj_model
  rng = np.random.default_rng(0)
  d = mujoco.MjData(m)
  mujoco.mj_resetDataKeyframe(m, d, 0)
  yaw, roll = 0.7, 0.2  # a turned and rolled base: its own frame is not the world's
  q = np.array([np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)])
  qr = np.array([np.cos(roll / 2), np.sin(roll / 2), 0, 0])
  quat = np.zeros(4)
  mujoco.mju_mulQuat(quat, q, qr)
  d.qpos[3:7] = quat
  d.qvel[:] = rng.normal(0, 1.0, m.nv)
  d.ctrl[:] = np.asarray(anymal_c.STANDING_JOINTS) + rng.normal(0, 0.3, m.nu)
  mujoco.mj_forward(m, d)
  dx = jax.jit(mjx.forward)(sc.mjx_model, mjx.put_data(m, d))
  want = np.sum(np.abs(d.qfrc_actuator[6:] * d.qvel[6:]))
  assert want > 1.0  # the PD actuators push against the joints' speeds
  np.testing.assert_allclose(float(effort.mechanical_power(dx)), want, rtol=1e-4)
  R = np.zeros(9)
  mujoco.mju_quat2Mat(R, quat)
  v_body = R.reshape(3, 3).T @ d.qvel[:3]
  cmd = np.array([0.6, -0.1, 0.3])
  np.testing.assert_allclose(
      float(effort.tracking_error(dx, jnp.asarray(cmd, jnp.float32))),
      np.linalg.norm(v_body[:2] - cmd[:2]),
      rtol=1e-5,
  )


def test_edge_effort_against_numpy():
  rng = np.random.default_rng(1)
  n = 80
  xy = rng.uniform(-1.2, 1.2, (n, 2)).astype(np.float32)
  energy = rng.uniform(0, 30, n).astype(np.float32)
  track = rng.uniform(0, 0.5, n).astype(np.float32)
  t = np.arange(n, dtype=np.float32) * 0.1
  valid = rng.uniform(size=n) > 0.2
  a, b = np.array([-1.0, -0.5], np.float32), np.array([1.0, 0.5], np.float32)
  cfg = EdgeConfig(corridor_width=0.4, min_samples=1)
  got = edge_effort(xy, energy, track, t, valid, a, b, 1.0, cfg)
  # reference: the distance to the segment by dense sampling of it, the same samples' sums
  seg = a + np.linspace(0, 1, 20001)[:, None] * (b - a)
  dist = np.min(np.linalg.norm(xy[:, None] - seg[None], axis=-1), axis=1)
  use = valid & (dist <= 0.4) & (t > 1.0)
  assert 3 < use.sum() < n
  np.testing.assert_allclose(
      float(got.energy_per_m), energy[use].sum() / np.linalg.norm(b - a), rtol=1e-4
  )
  np.testing.assert_allclose(float(got.tracking), track[use].mean(), rtol=1e-4)
  # the same samples as the traversal cost counts
  assert int(edge_traversal_cost(xy, energy, t, valid, a, b, 1.0, cfg).n_samples) == use.sum()
  none = edge_effort(xy, energy, track, t, valid, a, b, 100.0, cfg)
  assert float(none.energy_per_m) == 0.0 and float(none.tracking) == 0.0
