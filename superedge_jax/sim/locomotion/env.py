"""Velocity-command tracking for ANYmal C on the project's terrains, as a Brax ``Env``.

The env holds only static data (scene, ids, config, terrain distribution); ``reset(rng)``
and ``step(state, action)`` are pure. Each env's terrain is drawn from ``dist`` at reset and
carried in ``state.info["hdata"]`` (MuJoCo hfield data), and every step runs the MJX model
with that terrain, so one compiled step serves every terrain. Friction and base mass are
randomised by Brax's domain-randomisation wrapper (:func:`randomize`). The terrain is not
randomised through that wrapper: it keeps the batched model as a constant of the compiled
program, which for 4096 envs x 201 x 201 heights is 660 MB baked into the executable
(5 min compiles, 1.6 GB of compilation cache, measured on an H100).

Observation (45, proprioceptive, with uniform noise): base angular velocity (base frame),
gravity in the base frame, joint positions minus the standing pose, joint velocities, last
action, command (vx, vy, wz). With ``privileged_critic`` (default) the env's observation is a
dict: the policy's 45 under "state" and, under "privileged_state", a noise-free copy plus
quantities the robot cannot sense (base velocity, height above ground, foot contacts and air
times) that only PPO's value function reads (an asymmetric critic). Action (12): joint position offsets around the standing pose,
times ``action_scale``, sent to the position servos. Control at 50 Hz (5 x 4 ms substeps).
Termination: the fall rule of :mod:`superedge_jax.sim.locomotion.fall`, or leaving the terrain.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Dict

import jax
import jax.numpy as jnp
from brax.envs.base import Env, State
from mujoco import mjx

from superedge_jax.sim import scene as sim_scene
from superedge_jax.sim.locomotion import fall as locomotion_fall
from superedge_jax.sim.rotations import quat_to_mat
from superedge_jax.sim.scene import anymal_c
from superedge_jax.sim.terrain import distributions
from superedge_jax.sim.terrain.heightfield import height_at

OBS_SIZE = 45
PRIVILEGED_SIZE = (
    OBS_SIZE + 12
)  # + base velocity (3), height above ground (1), foot contacts and air times (8)
ACT_SIZE = 12


@dataclasses.dataclass(frozen=True)
class RewardScales:
  """Weights of the joystick task's reward terms."""

  tracking_lin_vel: float = 1.5
  tracking_ang_vel: float = 0.8
  lin_vel_z: float = -2.0
  ang_vel_xy: float = -0.05
  orientation: float = -1.0
  torques: float = -0.00002
  action_rate: float = -0.01
  feet_air_time: float = 0.5
  foot_slip: float = -0.1
  stand_still: float = -0.5
  termination: float = -1.0  # once per episode, not times dt, added after the clip below


@dataclasses.dataclass(frozen=True)
class EnvConfig:
  """The locomotion env's control, observation noise, command ranges, randomisation and fall rule."""

  n_substeps: int = 5
  action_scale: float = 0.5
  obs_noise: float = 0.05
  tracking_sigma: float = 0.25
  vx_range: tuple = (-0.6, 1.0)
  vy_range: tuple = (-0.4, 0.4)
  wz_range: tuple = (-1.0, 1.0)
  zero_command_prob: float = 0.1
  turn_only_prob: float = 0.1
  command_period: int = 250  # control steps between command resamples (5 s)
  spawn_range: float = 6.0  # spawn xy uniformly in [-r, r]^2, m
  only_positive_rewards: bool = True  # clip the shaped reward of a step at 0 (as legged_gym
  # does): with a negative per-step reward the policy
  # learns that ending the episode early pays
  privileged_critic: bool = True  # obs is {"state": the policy's 45, "privileged_state": for the
  # value function only} (see ``AnymalJoystick.observe``)
  rewards: RewardScales = RewardScales()
  fall: locomotion_fall.FallConfig = locomotion_fall.FallConfig()


class AnymalJoystick(Env):
  """Brax env: the ANYmal C tracking velocity commands on per-env terrains (PPO training and evaluation)."""

  def __init__(
      self,
      scene: sim_scene.Scene = None,
      cfg: EnvConfig = EnvConfig(),
      dist: distributions.TerrainDistribution = None,
  ):
    self.scene = scene or sim_scene.build_scene()
    self.cfg = cfg
    self.dist = dist  # None: every env walks on the scene's own terrain
    if dist is not None:
      sim_scene.check_distribution(dist, self.scene.cfg)
    self.sys = self.scene.mjx_model
    m = self.scene.mj_model
    self._default = jnp.asarray(anymal_c.STANDING_JOINTS, jnp.float32)
    self._base_geoms = jnp.asarray(self.scene.base_geoms)
    self._knee_geoms = jnp.asarray(self.scene.knee_geoms)
    self._feet = jnp.asarray(self.scene.foot_geoms)
    self._base_r = jnp.asarray(m.geom_size[list(self.scene.base_geoms), 0], jnp.float32)
    self._knee_r = jnp.asarray(m.geom_size[list(self.scene.knee_geoms), 0], jnp.float32)
    self._foot_r = jnp.asarray(m.geom_size[list(self.scene.foot_geoms), 0], jnp.float32)

  # -- Brax Env interface -----------------------------------------------------------
  @property
  def observation_size(self):
    if self.cfg.privileged_critic:
      return {"state": (OBS_SIZE,), "privileged_state": (PRIVILEGED_SIZE,)}
    return OBS_SIZE

  @property
  def action_size(self) -> int:
    return ACT_SIZE

  @property
  def backend(self) -> str:
    return "mjx"

  def terrain(self, hdata):
    return locomotion_fall.heightfield_from_hdata(hdata, self.scene.cfg)

  def sample_hdata(self, rng):
    if self.dist is None:
      return self.sys.hfield_data
    return sim_scene.hfield_data(
        distributions.sample_terrain(rng, self.dist).heightfield.data, self.scene.cfg
    )

  def sample_command(self, rng):
    c = self.cfg
    k1, k2, k3, k4, k5 = jax.random.split(rng, 5)
    cmd = jnp.array(
        [
            jax.random.uniform(k1, minval=c.vx_range[0], maxval=c.vx_range[1]),
            jax.random.uniform(k2, minval=c.vy_range[0], maxval=c.vy_range[1]),
            jax.random.uniform(k3, minval=c.wz_range[0], maxval=c.wz_range[1]),
        ]
    )
    u = jax.random.uniform(k4)
    cmd = jnp.where(u < c.zero_command_prob, 0.0, cmd)
    turn = (u >= c.zero_command_prob) & (u < c.zero_command_prob + c.turn_only_prob)
    return jnp.where(turn, cmd * jnp.array([0.0, 0.0, 1.0]), cmd)

  def spawn(self, rng, hf):
    k_xy, k_yaw = jax.random.split(rng)
    xy = jax.random.uniform(k_xy, (2,), minval=-self.cfg.spawn_range, maxval=self.cfg.spawn_range)
    yaw = jax.random.uniform(k_yaw, minval=-jnp.pi, maxval=jnp.pi)
    ring = jnp.array([[0, 0], [0.45, 0.2], [0.45, -0.2], [-0.45, 0.2], [-0.45, -0.2]])
    ground = jnp.max(jax.vmap(lambda d: height_at(hf, xy[0] + d[0], xy[1] + d[1]))(ring))
    return xy, yaw, ground

  def reset(self, rng) -> State:
    k_spawn, k_cmd, k_next, k_terrain = jax.random.split(rng, 4)
    hdata = self.sample_hdata(k_terrain)
    sys = sim_scene.with_terrain(self.sys, hdata)
    hf = self.terrain(hdata)
    xy, yaw, ground = self.spawn(k_spawn, hf)
    qpos = jnp.asarray(self.scene.qpos_standing, jnp.float32)
    qpos = qpos.at[0:2].set(xy).at[2].set(ground + anymal_c.STANDING_HEIGHT + 0.02)
    qpos = qpos.at[3:7].set(jnp.array([jnp.cos(yaw / 2), 0.0, 0.0, jnp.sin(yaw / 2)]))
    data = mjx.make_data(sys).replace(qpos=qpos, ctrl=self._default)
    data = mjx.forward(sys, data)
    info = {
        "rng": k_next,
        "command": self.sample_command(k_cmd),
        "last_act": jnp.zeros(ACT_SIZE),
        "feet_air_time": jnp.zeros(4),
        "last_contact": jnp.zeros(4, bool),
        "step": jnp.int32(0),
        "hdata": hdata,
        "last_feet": data.geom_xpos[self._feet],
        "rewards": {k: jnp.float32(0) for k in dataclasses.asdict(self.cfg.rewards)},
    }
    obs = self.observe(data, info, jax.random.key(0), hf, jnp.ones(4, bool), noise=False)
    metrics = {"fell": jnp.float32(0), **{f"reward/{k}": jnp.float32(0) for k in info["rewards"]}}
    return State(data, obs, jnp.float32(0), jnp.float32(0), metrics, info)

  def step(self, state: State, action) -> State:
    c = self.cfg
    rng, k_noise, k_cmd = jax.random.split(state.info["rng"], 3)
    target = self._default + c.action_scale * action
    data = state.pipeline_state.replace(ctrl=target)
    hdata = state.info["hdata"]
    data = sim_scene.step_n(sim_scene.with_terrain(self.sys, hdata), data, c.n_substeps)
    hf = self.terrain(hdata)
    info = dict(state.info)
    feet = data.geom_xpos[self._feet]
    contact = locomotion_fall.clearance(hf, feet, self._foot_r) < 0.01
    first = (info["feet_air_time"] > 0) & contact
    dt = c.n_substeps * self.sys.opt.timestep
    info["feet_air_time"] = info["feet_air_time"] + dt
    fell = self.fallen(hf, data)
    out = (jnp.abs(data.qpos[0]) > self.scene.cfg.size[0] - 0.6) | (
        jnp.abs(data.qpos[1]) > self.scene.cfg.size[1] - 0.6
    )
    nan = ~jnp.all(jnp.isfinite(data.qpos))
    done = fell | out | nan
    terms = self._rewards(data, action, info, feet, dt, contact, first, done & ~out)
    scales = dataclasses.asdict(c.rewards)
    shaped = sum(terms[k] * scales[k] for k in scales if k != "termination") * dt
    shaped = jnp.maximum(shaped, 0.0) if c.only_positive_rewards else shaped
    reward = jnp.clip(shaped + scales["termination"] * terms["termination"], -10.0, 10.0)
    reward = jnp.where(nan, 0.0, reward)
    info["feet_air_time"] = info["feet_air_time"] * ~contact
    info["last_contact"] = contact
    info["last_act"] = action
    info["last_feet"] = feet
    info["step"] = info["step"] + 1
    resample = info["step"] % c.command_period == 0
    info["command"] = jnp.where(resample, self.sample_command(k_cmd), info["command"])
    info["rng"] = rng
    info["rewards"] = terms
    obs = self.observe(data, info, k_noise, hf, contact)
    metrics = dict(state.metrics)  # wrappers may add their own entries
    metrics.update(
        {"fell": fell.astype(jnp.float32), **{f"reward/{k}": v for k, v in terms.items()}}
    )
    obs = jax.tree.map(lambda o: jnp.where(nan, 0.0, o), obs)
    return state.replace(
        pipeline_state=data,
        obs=obs,
        reward=reward,
        done=done.astype(jnp.float32),
        metrics=metrics,
        info=info,
    )

  # -- observation and rewards --------------------------------------------------------
  def observation(self, data, info, key, noise=True):
    return observation(
        data,
        info["last_act"],
        info["command"],
        self._default,
        key,
        self.cfg.obs_noise if noise else 0.0,
    )

  def observe(self, data, info, key, hf, contact, noise=True):
    """What the learner sees: the policy's observation, or with ``privileged_critic`` a dict
    of it ("state") and the value function's input ("privileged_state": the same without
    noise plus the base velocity in the base frame, base height above the ground, foot
    contacts and air times; none of which the deployed policy needs)."""
    obs = self.observation(data, info, key, noise)
    if not self.cfg.privileged_critic:
      return obs
    R = quat_to_mat(data.qpos[3:7])
    ground = height_at(hf, data.qpos[0], data.qpos[1])
    priv = jnp.concatenate(
        [
            self.observation(data, info, key, noise=False),
            R.T @ data.qvel[0:3],
            (data.qpos[2] - ground)[None],
            contact.astype(jnp.float32),
            info["feet_air_time"],
        ]
    )
    return {"state": obs, "privileged_state": priv}

  def fallen(self, hf, data) -> jax.Array:
    """The fall rule (:func:`superedge_jax.sim.locomotion.fall.fell`) for this robot's geoms."""
    return locomotion_fall.fell(
        hf,
        data.qpos[3:7],
        data.geom_xpos[self._base_geoms],
        self._base_r,
        data.geom_xpos[self._knee_geoms],
        self._knee_r,
        self.cfg.fall,
    )

  def _rewards(self, data, action, info, feet, dt, contact, first, fell) -> Dict[str, Any]:
    R = quat_to_mat(data.qpos[3:7])
    v_local = R.T @ data.qvel[0:3]
    w_local = data.qvel[3:6]
    cmd = info["command"]
    sig = self.cfg.tracking_sigma
    up = R[:, 2]
    foot_speed = jnp.linalg.norm(feet[:, :2] - info["last_feet"][:, :2], axis=1) / dt
    moving = jnp.linalg.norm(cmd) > 0.05
    return {
        "tracking_lin_vel": jnp.exp(-jnp.sum((cmd[:2] - v_local[:2]) ** 2) / sig),
        "tracking_ang_vel": jnp.exp(-((cmd[2] - w_local[2]) ** 2) / sig),
        "lin_vel_z": v_local[2] ** 2,
        "ang_vel_xy": jnp.sum(w_local[:2] ** 2),
        "orientation": jnp.sum(up[:2] ** 2),
        "torques": jnp.sum(data.actuator_force**2),
        "action_rate": jnp.sum((action - info["last_act"]) ** 2),
        "feet_air_time": jnp.sum((info["feet_air_time"] - 0.1) * first) * moving,
        "foot_slip": jnp.sum(contact * info["last_contact"] * foot_speed**2),
        "stand_still": jnp.sum(jnp.abs(data.qpos[7:] - self._default)) * ~moving,
        "termination": fell.astype(jnp.float32),
    }


def observation(data, last_action, command, default_pose, key, noise: float):
  """The policy's 45-d proprioceptive observation from MJX data (shared with collection)."""
  R = quat_to_mat(data.qpos[3:7])
  obs = jnp.concatenate(
      [
          data.qvel[3:6],  # base angular velocity, base frame
          R.T @ jnp.array([0.0, 0.0, -1.0]),  # gravity in the base frame
          data.qpos[7:] - default_pose,  # joint positions
          data.qvel[6:] * 0.1,  # joint velocities (scaled)
          last_action,
          command,
      ]
  )
  return obs + noise * jax.random.uniform(key, obs.shape, minval=-1.0, maxval=1.0)


def randomize(sys, rng, scene: sim_scene.Scene):
  """Per-env friction (x0.6 to x1.25) and base mass (-2 to +5 kg); the terrain is drawn at
  reset (see the module doc). Returns ``(batched_sys, in_axes)`` for Brax's
  ``DomainRandomizationVmapWrapper``."""
  base = scene.base_body

  @jax.vmap
  def one(key):
    k_f, k_m = jax.random.split(key)
    friction = sys.geom_friction.at[:, 0].multiply(jax.random.uniform(k_f, minval=0.6, maxval=1.25))
    mass = sys.body_mass.at[base].add(jax.random.uniform(k_m, minval=-2.0, maxval=5.0))
    return friction, mass

  friction, mass = one(rng)
  in_axes = jax.tree.map(lambda x: None, sys)
  in_axes = in_axes.tree_replace({"geom_friction": 0, "body_mass": 0})
  sys = sys.tree_replace({"geom_friction": friction, "body_mass": mass})
  return sys, in_axes
