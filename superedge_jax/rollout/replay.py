"""Replays of a plan: how often the robot fails on each look-ahead edge from one plan-time state.

In: a :class:`superedge_jax.rollout.env.RolloutEnv`, one env's state right after a plan
(``EnvState`` with its path) and that plan's :class:`EdgeRecord`, a key and a
:class:`ReplayConfig`. Out: ``fails`` (K, M) bool, replay ``m`` failed on look-ahead edge ``k``.

Each replay walks the same planned path with the physics and policy of the collection and
none of its planning: no replanning, no memory, no sensors. It keeps the plan-time base and
joint state, the terrain and the path, and draws the randomness a real run has: the policy's
observation noise (from the replay's own key), friction and base mass from the locomotion
policy's training ranges (``sim.locomotion.env.randomize``: friction x0.6 to x1.25, base mass
-2 to +5 kg) and a small start perturbation (base position, heading and velocity). A replay
runs ``steps`` control steps, its clock restarted at 0 so that the rollout timeout never cuts
it. A failure (fall or stuck) is blamed as ``rollout.blame`` blames a rollout's: on the edge
the robot was on when it fell, or, stuck, the edge ``STUCK_AHEAD_M`` ahead along the path;
a failure farther than the corridor width from every look-ahead edge counts for none.
The per-edge failure frequency ``fails.mean(-1)`` is what ``classifier.bound`` turns into the
label-noise bound.
"""
from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from mujoco import mjx

from superedge_jax.data.dataset import FELL, STUCK
from superedge_jax.rollout.blame import STUCK_AHEAD_M, blamed_index, path_projection
from superedge_jax.rollout.env import EdgeRecord, EnvState, RolloutEnv
from superedge_jax.sim import scene as S

FRICTION_RANGE = (0.6, 1.25)  # sim.locomotion.env.randomize
MASS_RANGE = (-2.0, 5.0)      # kg added to the base


@dataclasses.dataclass(frozen=True)
class ReplayConfig:
  """How many replays of each plan, how long, and their perturbations."""
  replays: int = 8            # M
  steps: int = 500            # control steps per replay (50 Hz: 10 s)
  xy_sigma: float = 0.02      # m, base position
  yaw_sigma: float = 0.03     # rad, heading
  vel_sigma: float = 0.05     # m/s, base linear velocity
  randomize_dynamics: bool = True  # friction and base mass from the policy's training ranges

  def validate(self, ctrl_dt: float = None, timeout_s: float = None):
    if int(self.replays) < 2:
      raise ValueError(f"replay.replays must be >= 2 (the leave-one-out bound needs two), got {self.replays}")
    if int(self.steps) < 1:
      raise ValueError(f"replay.steps must be >= 1, got {self.steps}")
    for name in ("xy_sigma", "yaw_sigma", "vel_sigma"):
      if not getattr(self, name) >= 0:
        raise ValueError(f"replay.{name} must be >= 0, got {getattr(self, name)}")
    if ctrl_dt is not None and timeout_s is not None and self.steps * ctrl_dt >= timeout_s:
      raise ValueError(f"replay.steps={self.steps} ({self.steps * ctrl_dt:.1f} s) must be shorter than "
                       f"collect.rollout_timeout_s={timeout_s}")
    return self


def _yaw_quat(q, dyaw):
  """``q`` (w, x, y, z) turned by ``dyaw`` about the world z axis."""
  c, s = jnp.cos(dyaw / 2), jnp.sin(dyaw / 2)
  w, x, y, z = q[0], q[1], q[2], q[3]
  return jnp.array([c * w - s * z, c * x - s * y, c * y + s * x, c * z + s * w])


def perturbed(env: RolloutEnv, s: EnvState, key, cfg: ReplayConfig):
  """One replay's start: ``(state, model)``, the state's base moved and turned a little, its
  clock at 0, its own key; the model with this replay's friction and base mass."""
  k_xy, k_yaw, k_v, k_f, k_m, k_run = jax.random.split(key, 6)
  d = s.data
  q = d.qpos.at[0:2].add(cfg.xy_sigma * jax.random.normal(k_xy, (2,)))
  q = q.at[3:7].set(_yaw_quat(q[3:7], cfg.yaw_sigma * jax.random.normal(k_yaw)))
  v = d.qvel.at[0:3].add(cfg.vel_sigma * jax.random.normal(k_v, (3,)))
  model = env.scene.mjx_model
  if cfg.randomize_dynamics:
    f = jax.random.uniform(k_f, minval=FRICTION_RANGE[0], maxval=FRICTION_RANGE[1])
    dm = jax.random.uniform(k_m, minval=MASS_RANGE[0], maxval=MASS_RANGE[1])
    model = model.replace(geom_friction=model.geom_friction.at[:, 0].multiply(f),
                          body_mass=model.body_mass.at[env.scene.base_body].add(dm))
  d = mjx.kinematics(S.with_terrain(model, s.hdata), d.replace(qpos=q, qvel=v))
  stuck = s.stuck._replace(anchor=q[0:2], anchor_time=jnp.float32(0))
  return s.replace(data=d, time=jnp.float32(0), stuck=stuck, key=k_run), model


def replay_once(env: RolloutEnv, s: EnvState, key, cfg: ReplayConfig) -> EnvState:
  """One replay's final state (an ended rollout stays frozen where it ended)."""
  s, model = perturbed(env, s, key, cfg)
  return jax.lax.scan(lambda x, _: (env.control_step(x, model), None), s, None, length=cfg.steps)[0]


def failed_edges(rec: EdgeRecord, outcome, xy, corridor_width: float, stuck_ahead: float = STUCK_AHEAD_M):
  """(K,) bool: the look-ahead edge a failure (``outcome`` FELL or STUCK at ``xy``) is blamed on."""
  failed = (outcome == FELL) | (outcome == STUCK)
  ahead = jnp.where(outcome == STUCK, stuck_ahead, 0.0)
  k = blamed_index(rec.a, rec.b, rec.valid, xy, ahead)
  near = jnp.min(path_projection(rec.a, rec.b, rec.valid, xy)[1]) <= corridor_width
  return failed & near & rec.valid & (jnp.arange(rec.a.shape[0]) == k)


def replay_plan(env: RolloutEnv, s: EnvState, rec: EdgeRecord, key, cfg: ReplayConfig):
  """One env's plan replayed ``cfg.replays`` times: ``(fails (K, M) bool, outcomes (M,))``."""
  ends = jax.vmap(lambda k: replay_once(env, s, k, cfg))(jax.random.split(key, cfg.replays))
  fails = jax.vmap(lambda o, xy: failed_edges(rec, o, xy, env.cfg.edges.corridor_width))(
      ends.outcome, ends.data.qpos[:, :2])
  return fails.T, ends.outcome
