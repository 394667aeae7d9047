"""SuperEdge data collection (the paper's Algorithm 1) for many ANYmal C robots at once.

One *chunk* is one jitted call: every env starts a fresh rollout, then runs rollouts back
to back for ``replans_per_chunk`` replan periods. The loop is nested ``lax.scan``s with
static periods (no ``lax.cond`` under ``vmap``)::

  replan period (scan over the batch, replans_per_chunk times):
    reset envs whose rollout ended (fresh terrain, start pose, goal, empty memory): every
      env draws and keeps the draw if its rollout ended, or (reset_fraction > 0) only those
      envs draw, gathered in blocks of ceil(reset_fraction * num_envs) by a ``while_loop``
      at the batch level
    lidar period (scan over the batch, control_per_replan / lidar_every times):
      lidar scan of every env -> point memory (vmapped per env, or with lidar.method
        "pooled" the rays of all envs cast together)
      (per env, vmapped from here)
      (first lidar period only) plan with the naive length cost; the first K edges of the
        plan -> edge height fields from the memory, including this scan
      sample period (scan, lidar_every / sample_every times):
        control step (scan, sample_every times): pure pursuit -> policy -> MJX substeps,
          end of rollout on goal / fall / stuck / timeout / non-finite state
        record a sample (x, y, cost, time, energy and speed-tracking error of the period)

A rollout that ends mid-period keeps its env frozen (masked) until the next replan period
starts, where the env resets; the idle time is at most one replan period per rollout.
Labels come after the chunk (:func:`label_chunk`): each recorded edge's traversal cost is
the mean sample cost in its corridor after its plan time, within the same rollout
(:func:`superedge_jax.edges.edge_traversal_cost`). Edges are kept when the rollout ended
inside the chunk (rollouts cut by the chunk's end are dropped, so that no edge is called
safe only because time ran out), the rollout's state stayed finite, and the edge holds at
least ``min_samples`` samples. Chunks are independent (own keys from the seed and the chunk
index), so a resumed collection equals an uninterrupted one.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct
from mujoco import mjx

from superedge_jax import edges as ED
from superedge_jax import effort as EF
from superedge_jax import graph as GR
from superedge_jax import lidar as LI
from superedge_jax import memory as ME
from superedge_jax import planner as PL
from superedge_jax import scene as S
from superedge_jax import terrain as T
from superedge_jax import tracker as TR
from superedge_jax.locomotion import env as E
from superedge_jax.locomotion import fall as F
from superedge_jax.scene import anymal_c

# rollout outcomes (the codes of the dataset's ``outcome`` field)
from superedge_jax.dataset import FELL, GOAL, NONFINITE, OUTCOMES, RUNNING, STUCK, TIMEOUT  # noqa: E402,F401


@dataclasses.dataclass(frozen=True)
class CollectConfig:
  num_envs: int = 2
  terrain: str = "train"            # terrain distribution (terrains/<name>.json)
  replans_per_chunk: int = 40       # replan periods per chunk (one jitted call)
  control_per_replan: int = 50      # control steps (50 Hz) between replans: 1 s
  lidar_every: int = 25             # control steps between lidar scans: 0.5 s
  sample_every: int = 5             # control steps between samples: 0.1 s
  lookahead_edges: int = 4          # K: edges of each plan turned into examples
  rollout_timeout_s: float = 30.0   # at most the chunk's length (checked): a longer rollout could never end in one
  stuck_window_s: float = 6.0       # stuck: moved less than stuck_progress in this long
  stuck_progress: float = 0.3
  max_path_len: int = 64
  # > 0: every replan, only the envs whose rollout ended draw their next terrain, start and
  # goal, in blocks of ceil(reset_fraction * num_envs) envs (a loop of as many blocks as
  # needed); 0: every env draws every replan and keeps the draw where its rollout ended.
  # Same data either way (tested); the blocks add compile time and paid nothing on CPU.
  reset_fraction: float = 0.0
  lidar: LI.LidarConfig = LI.LidarConfig(azimuth_steps=180, max_range=10.0)
  memory: ME.MemoryConfig = ME.MemoryConfig(capacity=16384)
  edges: ED.EdgeConfig = ED.EdgeConfig()
  graph: GR.GraphConfig = GR.GraphConfig(num_nodes=400)
  tracker: TR.TrackerConfig = TR.TrackerConfig(max_speed=0.8, max_yaw_rate=1.0)
  fall: F.FallConfig = F.FallConfig()
  trace: bool = False               # also record the full qpos at every sample (for videos)

  def validate(self, terrain_cell=None):
    for name in ("num_envs", "replans_per_chunk", "control_per_replan", "lidar_every", "sample_every",
                 "lookahead_edges", "max_path_len"):
      v = getattr(self, name)
      if not isinstance(v, (int, np.integer)) or isinstance(v, bool) or v < 1:
        raise ValueError(f"collect.{name} must be an integer >= 1, got {v!r}")
    if self.control_per_replan % self.lidar_every:
      raise ValueError(f"collect.control_per_replan={self.control_per_replan} must be a multiple of "
                       f"collect.lidar_every={self.lidar_every}")
    if self.lidar_every % self.sample_every:
      raise ValueError(f"collect.lidar_every={self.lidar_every} must be a multiple of "
                       f"collect.sample_every={self.sample_every}")
    if self.lookahead_edges > self.max_path_len - 1:
      raise ValueError(f"collect.lookahead_edges={self.lookahead_edges} exceeds max_path_len - 1")
    if not 0.0 <= self.reset_fraction <= 1.0:
      raise ValueError(f"collect.reset_fraction must be in [0, 1], got {self.reset_fraction!r}")
    for name in ("rollout_timeout_s", "stuck_window_s", "stuck_progress"):
      if not getattr(self, name) > 0:
        raise ValueError(f"collect.{name} must be > 0, got {getattr(self, name)}")
    self.lidar.validate()
    self.memory.validate()
    self.edges.validate(terrain_cell)
    self.graph.validate()
    self.fall.validate()
    return self


@struct.dataclass
class EnvState:
  data: mjx.Data
  hdata: jax.Array        # (rows*cols,) this rollout's terrain as MuJoCo hfield data
  last_act: jax.Array     # (12,)
  command: jax.Array      # (3,)
  memory: ME.PointMemory
  path_xy: jax.Array      # (L, 2)
  path_valid: jax.Array   # (L,)
  goal: jax.Array         # () goal node
  time: jax.Array         # () rollout time, s
  alive: jax.Array        # () bool: the rollout is running
  fell_now: jax.Array     # () bool: fell since the last sample
  outcome: jax.Array      # () int32 outcome code of the current rollout
  rid: jax.Array          # () int32 rollout index within the chunk
  stuck: TR.StuckState
  walked: jax.Array       # () distance walked in this rollout, m
  energy: jax.Array       # () actuators' mechanical energy since the last sample, J
  track: jax.Array        # () time integral of the speed-tracking error since the last sample, m
  key: jax.Array


class EdgeRecord(NamedTuple):  # one per (replan, env, k)
  heights: jax.Array
  counts: jax.Array
  a: jax.Array
  b: jax.Array
  edge_id: jax.Array
  n_points: jax.Array
  distance: jax.Array
  t_plan: jax.Array
  rid: jax.Array
  lookahead: jax.Array
  valid: jax.Array
  evaluations: jax.Array  # edges the planner evaluated at this replan (0 for the naive planner)


class Sample(NamedTuple):  # one per (sample period, env)
  xy: jax.Array
  cost: jax.Array
  time: jax.Array
  rid: jax.Array
  valid: jax.Array
  qpos: jax.Array  # (19,) with cfg.trace, else (0,)
  energy: jax.Array    # actuators' mechanical energy over the sample period, J (effort.py)
  tracking: jax.Array  # mean speed-tracking error over the sample period, m/s


class RolloutRecord(NamedTuple):  # one per (rollout index, env)
  outcome: jax.Array
  component: jax.Array
  difficulty: jax.Array
  goal_xy: jax.Array
  end_time: jax.Array  # rollout time at its end, s (at the chunk's end for a running one)
  walked: jax.Array    # distance walked, m


class Collector(NamedTuple):
  cfg: CollectConfig
  scene: S.Scene
  graph: GR.Graph
  dist: T.TerrainDistribution
  run_chunk: Callable    # (key) -> (edges, samples, rollouts, final state)
  label: Callable        # (edges, samples, rollouts) -> dict of per-edge arrays
  # the loop's per-env stages, unjitted, for profiling (experiments/bench_collect_parts.py):
  # fresh(key, rid) -> (EnvState, RolloutRecord); lidar_batch(s) -> s (every env's scan, s
  # batched: how the loop scans); plan(s) -> (s, EdgeRecord);
  # control(s) -> s (one control step: pursuit, policy, substeps, end rules)
  parts: dict = None


def control_dt(scene_cfg: S.SceneConfig = None) -> float:
  """Seconds per control step: the locomotion env's physics substeps times the scene's timestep."""
  return E.EnvConfig().n_substeps * (scene_cfg or S.SceneConfig()).timestep


def replan_period_s(cfg: CollectConfig, scene_cfg: S.SceneConfig = None) -> float:
  """Seconds between replans: ``cfg.control_per_replan`` control steps."""
  return cfg.control_per_replan * control_dt(scene_cfg)


def env_sharding(num_envs: int, devices=None):
  """Envs split evenly over the local devices along a one-axis mesh ``("envs",)``. Local
  only: with several processes (``jax.distributed``) each runs its own chunks, see
  :func:`collect`."""
  devices = list(devices or jax.local_devices())
  if num_envs % len(devices):
    raise ValueError(f"collect.num_envs={num_envs} must be a multiple of the number of devices "
                     f"({len(devices)}): each device runs the same number of envs")
  mesh = jax.sharding.Mesh(np.array(devices), ("envs",))
  return jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("envs"))


def yaw_of(quat):
  w, x, y, z = quat[0], quat[1], quat[2], quat[3]
  return jnp.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def make_collector(policy: Callable, cfg: CollectConfig = CollectConfig(), dist: T.TerrainDistribution = None,
                   scene_cfg: S.SceneConfig = None, edge_model=None, nav=None) -> Collector:
  """Builds the jitted chunk function for ``policy(obs (45,)) -> action (12,)`` on terrains
  from ``dist`` (default: the distribution named ``cfg.terrain``). With ``edge_model`` (a
  :class:`superedge_jax.navigate.EdgeModel`) every replan uses the SuperEdge lazy planner
  (:func:`superedge_jax.navigate.superedge_plan` with ``nav``) instead of the naive one."""
  if edge_model is not None:
    from superedge_jax import navigate as NV
    nav = (nav or NV.NavConfig()).validate()
  dist = dist if dist is not None else T.load_distribution(cfg.terrain)
  scene_cfg = scene_cfg or S.scene_config_for(dist)
  cfg.validate(scene_cfg.cell)
  scene = S.build_scene(scene_cfg)
  S.check_distribution(dist, scene.cfg)
  env = E.AnymalJoystick(scene, E.EnvConfig(fall=cfg.fall))
  graph = GR.build_graph(tuple(dist.size), cfg.graph)
  sys = scene.mjx_model
  sc = scene.cfg
  ctrl_dt = control_dt(sc)
  chunk_s = cfg.replans_per_chunk * replan_period_s(cfg, sc)
  if cfg.rollout_timeout_s > chunk_s + 1e-6:
    # rollouts cut by the chunk's end are dropped, so one that may run longer than a chunk
    # could never be labelled: the timeout would never fire and long rollouts would be lost
    raise ValueError(f"collect.rollout_timeout_s={cfg.rollout_timeout_s} exceeds the chunk's {chunk_s:g} s "
                     f"(collect.replans_per_chunk={cfg.replans_per_chunk} x control_per_replan="
                     f"{cfg.control_per_replan} x {ctrl_dt:g} s)")
  default = jnp.asarray(anymal_c.STANDING_JOINTS, jnp.float32)
  q_stand = jnp.asarray(scene.qpos_standing, jnp.float32)
  template = jax.device_put(mjx.make_data(sys, device=jax.local_devices()[0]))  # this process's own device
  floor = sc.z_min - sc.base_depth
  mem_cfg, e_cfg, tr_cfg = cfg.memory, cfg.edges, cfg.tracker
  K, L = cfg.lookahead_edges, cfg.max_path_len
  n_lidar = cfg.control_per_replan // cfg.lidar_every
  n_sample = cfg.lidar_every // cfg.sample_every
  sample_s = cfg.sample_every * ctrl_dt

  def terrain_of(s: EnvState):
    return F.heightfield_from_hdata(s.hdata, sc)

  def fresh(key, rid):
    k_t, k_yaw, k_goal, k_next = jax.random.split(key, 4)
    t = T.sample_terrain(k_t, dist)  # keep in step with first_terrain_keys()
    hd = S.hfield_data(t.heightfield.data, sc)
    yaw = jax.random.uniform(k_yaw, minval=-jnp.pi, maxval=jnp.pi)
    ground = T.height_at(t.heightfield, 0.0, 0.0)
    q = q_stand.at[0:2].set(0.0).at[2].set(ground + anymal_c.STANDING_HEIGHT + 0.02)
    q = q.at[3:7].set(jnp.array([jnp.cos(yaw / 2), 0.0, 0.0, jnp.sin(yaw / 2)]))
    # the body and geom poses only: the first control step's mjx.step runs the whole forward
    # pass (contacts, constraints, solver) from qpos, qvel and ctrl alone, so a full
    # mjx.forward here changed no result and put a second forward pass in the program
    d = mjx.kinematics(sys.replace(hfield_data=hd), template.replace(qpos=q, ctrl=default))
    goal = GR.sample_goal(k_goal, graph)
    st = EnvState(d, hd, jnp.zeros(12), jnp.zeros(3), ME.init_memory(mem_cfg), jnp.zeros((L, 2)),
                  jnp.zeros((L,), bool), goal, jnp.float32(0), jnp.bool_(True), jnp.bool_(False),
                  jnp.int32(RUNNING), jnp.asarray(rid, jnp.int32), TR.init_stuck(jnp.zeros(2)), jnp.float32(0), jnp.float32(0),
                  jnp.float32(0), k_next)
    return st, RolloutRecord(jnp.int32(RUNNING), t.component, t.difficulty, graph.nodes[goal], jnp.float32(0),
                             jnp.float32(0))

  def plan(s: EnvState):
    xy = s.data.qpos[:2]
    start = GR.nearest_node(graph, xy)
    if edge_model is None:
      p = PL.astar(graph, start, s.goal, graph.edge_length, max_path_len=L)
      n_eval = jnp.int32(0)
    else:
      res = NV.superedge_plan(graph, s.memory.points, s.memory.valid, xy, s.data.qpos[2], start, s.goal,
                              edge_model, e_cfg, nav, max_path_len=L)
      p, n_eval = res.plan, res.evaluations
    valid = p.nodes >= 0
    path_xy = graph.nodes[jnp.maximum(p.nodes, 0)]
    a, b = path_xy[:K], path_xy[1:K + 1]
    ok = valid[1:K + 1] & s.alive
    ref_z = s.data.qpos[2]
    fields = jax.vmap(lambda aa, bb: ED.edge_heightfield(s.memory.points, s.memory.valid, aa, bb, ref_z, e_cfg))(a, b)
    dist_k = jax.vmap(lambda aa, bb: ED.segment_distance(xy[None], aa, bb)[0])(a, b)
    rec = EdgeRecord(fields.heights.astype(jnp.float16), fields.counts.astype(jnp.float16), a, b,
                     p.edges[:K], fields.n_points, dist_k, jnp.broadcast_to(s.time, (K,)),
                     jnp.broadcast_to(s.rid, (K,)), jnp.arange(K, dtype=jnp.int32), ok,
                     jnp.broadcast_to(n_eval * s.alive, (K,)))
    return s.replace(path_xy=path_xy, path_valid=valid & p.found), rec

  def lidar_batch(s: EnvState):  # every env's scan into its memory (vmapped, or "pooled": cast together)
    ks = jax.vmap(jax.random.split)(s.key)
    hfs = jax.vmap(terrain_of)(s)
    sc_ = LI.scan_batch(ks[:, 1], hfs, s.data.qpos[:, :3], s.data.qpos[:, 3:7], cfg.lidar, floor)
    mem = jax.vmap(lambda m, p, v, a: ME.insert(m, p, v & a, mem_cfg))(s.memory, sc_.points, sc_.valid, s.alive)
    return s.replace(memory=mem, key=ks[:, 0])

  def control(s: EnvState):
    d = s.data
    pose = jnp.stack([d.qpos[0], d.qpos[1], yaw_of(d.qpos[3:7])])
    cmd = TR.pure_pursuit(pose, s.path_xy, s.path_valid, tr_cfg)
    has_path = jnp.any(s.path_valid)
    command = jnp.array([cmd.forward, 0.0, cmd.yaw_rate]) * has_path
    k, k_obs = jax.random.split(s.key)
    obs = E.observation(d, s.last_act, command, default, k_obs, env.cfg.obs_noise)
    act = policy(obs)
    m = sys.replace(hfield_data=s.hdata)
    d2 = S.step_n(m, d.replace(ctrl=default + env.cfg.action_scale * act), env.cfg.n_substeps)
    t2 = s.time + ctrl_dt
    finite = jnp.all(jnp.isfinite(d2.qpos)) & jnp.all(jnp.isfinite(d2.qvel))
    # a blown-up step is not kept: the env holds its last finite state until it resets
    d2 = jax.tree.map(lambda a, b: jnp.where(finite, a, b), d2, d)
    fell = env.fallen(terrain_of(s), d2) & finite
    reached = TR.goal_reached(d2.qpos[:2], graph.nodes[s.goal], tr_cfg.goal_tolerance) & finite
    stuck_state, stuck = TR.update_stuck(s.stuck, d2.qpos[:2], t2, cfg.stuck_progress, cfg.stuck_window_s)
    # on the control step whose nominal time reaches the timeout: the float32 sum of ctrl_dt's
    # drifts (30 steps of 0.02 s can sum to just under 0.6), and a timeout at the chunk's length
    # that missed its last step left the rollout running, its edges unlabelled
    timeout = t2 >= cfg.rollout_timeout_s - 0.5 * ctrl_dt
    outcome = jnp.select([~finite, fell, reached, stuck, timeout],
                         [NONFINITE, FELL, GOAL, STUCK, TIMEOUT], RUNNING).astype(jnp.int32)
    step_len = jnp.linalg.norm(d2.qpos[:2] - d.qpos[:2])
    energy = s.energy + EF.mechanical_power(d2) * ctrl_dt
    track = s.track + EF.tracking_error(d2, command) * ctrl_dt
    new = s.replace(data=d2, last_act=act, command=command, time=t2, stuck=stuck_state, key=k, walked=s.walked + step_len,
                    energy=energy, track=track,
                    alive=outcome == RUNNING, fell_now=s.fell_now | fell, outcome=outcome)
    # an ended rollout stays frozen (its final pose and outcome) until the next replan
    return jax.tree.map(lambda n, o: jnp.where(s.alive, n, o), new, s.replace(key=k))

  def sample(s: EnvState, was_alive):
    # the sample at which the rollout ended (was_alive and now not alive) carries the failure's cost
    ended_stuck = was_alive & (s.outcome == STUCK)
    cost = jnp.where(s.fell_now, e_cfg.fall_cost, jnp.where(ended_stuck, e_cfg.stuck_cost, 0.0))
    rec = Sample(s.data.qpos[:2], cost, s.time, s.rid,
                 was_alive & (s.outcome != NONFINITE), s.data.qpos if cfg.trace else jnp.zeros((0,)),
                 s.energy, s.track / sample_s)
    return s.replace(fell_now=jnp.bool_(False), energy=jnp.float32(0), track=jnp.float32(0)), rec

  def control_steps(s):
    s, _ = jax.lax.scan(lambda c, _: (control(c), None), s, None, length=cfg.sample_every)
    return s

  def sample_period(s, _):
    was_alive = s.alive | s.fell_now
    s = control_steps(s)
    return sample(s, was_alive)

  def sample_periods(s):  # every env's sample periods of one lidar period
    return jax.vmap(lambda x: jax.lax.scan(sample_period, x, None, length=n_sample))(s)

  def end_record(s: EnvState, tables):
    # envs whose rollout ended: record its outcome (the next one starts at this replan)
    outcomes, end_t, walked = tables
    ended = ~s.alive
    outcomes = outcomes.at[s.rid].set(jnp.where(ended, s.outcome, outcomes[s.rid]))
    end_t = end_t.at[s.rid].set(jnp.where(ended, s.time, end_t[s.rid]))
    walked = walked.at[s.rid].set(jnp.where(ended, s.walked, walked[s.rid]))
    return outcomes, end_t, walked

  def period(s: EnvState):  # all envs, one replan period of n_lidar lidar periods
    # each lidar period scans at the batch level, then walks its sample periods per env; the
    # first one plans between the two, on the memory including its scan. One scan over the
    # lidar periods with the plan under a batch-level cond (one predicate for all envs: a
    # branch, not a select) puts the lidar and control steps in the program once, not twice
    # (a first lidar period unrolled before the scan of the others doubled the compile).
    def lidar_period(c, j):
      s, edges = c
      s = lidar_batch(s)
      s, edges = jax.lax.cond(j == 0, jax.vmap(plan), lambda x: (x, edges), s)
      s, samples = sample_periods(s)
      return (s, edges), samples

    edges0 = jax.tree.map(lambda x: jnp.zeros(x.shape, x.dtype), jax.eval_shape(jax.vmap(plan), s)[1])
    (s, edges), samples = jax.lax.scan(lidar_period, (s, edges0), jnp.arange(n_lidar))
    samples = jax.tree.map(lambda x: jnp.swapaxes(x, 0, 1), samples)  # (envs, lidar periods, samples, ...)
    return s, (edges, samples)

  def fresh_for(s: EnvState, i):  # env s's next rollout, drawn at replan i
    return fresh(jax.random.fold_in(s.key, i), s.rid + 1)

  n_envs = cfg.num_envs
  block = int(math.ceil(cfg.reset_fraction * n_envs)) if cfg.reset_fraction > 0 else 0

  def reset_every_env(s, i):  # every env draws; kept where its rollout ended
    st_new, roll_new = jax.vmap(fresh_for, (0, None))(s, i)
    keep = jax.vmap(lambda e, n, o: jax.tree.map(lambda a, b: jnp.where(e, a, b), n, o))
    return keep(~s.alive, st_new, s), roll_new

  def reset_ended_envs(s, i):  # only the ended envs draw, `block` at a time
    ended = ~s.alive
    n_blocks = -(-n_envs // block)
    order = jnp.nonzero(ended, size=n_blocks * block, fill_value=n_envs)[0]  # ended envs first
    count = jnp.sum(ended)
    one = jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape[1:], x.dtype), s)
    _, roll_shape = jax.eval_shape(fresh_for, one, jax.ShapeDtypeStruct((), jnp.int32))
    roll0 = jax.tree.map(lambda x: jnp.zeros((n_envs,) + x.shape, x.dtype), roll_shape)

    def body(c):
      j, s, roll = c
      idx = jax.lax.dynamic_slice(order, (j * block,), (block,))  # n_envs: padding
      src = jax.tree.map(lambda x: x[jnp.minimum(idx, n_envs - 1)], s)
      new, r = jax.vmap(fresh_for, (0, None))(src, i)
      s = jax.tree.map(lambda a, b: a.at[idx].set(b, mode="drop"), s, new)
      roll = jax.tree.map(lambda a, b: a.at[idx].set(b, mode="drop"), roll, r)
      return j + 1, s, roll

    _, s, roll = jax.lax.while_loop(lambda c: c[0] * block < count, body, (jnp.int32(0), s, roll0))
    return s, roll

  def replan_period(carry, i):  # all envs: the resets at the batch level, the rest per env
    s, tables = carry
    started = ~s.alive
    tables = jax.vmap(end_record)(s, tables)
    s, roll_new = (reset_ended_envs if block else reset_every_env)(s, i)
    s, (edges, samples) = period(s)
    return (s, tables), (edges, samples, roll_new, started)

  def finish(s, tables, edges, samples, rolls, started, roll0):  # one env, after the chunk
    outcomes, end_t, walked = tables
    outcomes = outcomes.at[s.rid].set(s.outcome)  # the last rollout: RUNNING if cut by the chunk end
    end_t = end_t.at[s.rid].set(s.time)
    walked = walked.at[s.rid].set(s.walked)
    samples = jax.tree.map(lambda x: x.reshape((x.shape[0] * x.shape[1] * x.shape[2],) + x.shape[3:]), samples)
    # rollout table: index r holds rollout r's terrain (rollout 0 from the chunk start)
    rid_started = jnp.cumsum(started.astype(jnp.int32))  # rollout id started at each replan
    comp = jnp.zeros_like(outcomes).at[jnp.where(started, rid_started, outcomes.shape[0])].set(
        rolls.component, mode="drop").at[0].set(roll0.component)
    diff = jnp.zeros(outcomes.shape, jnp.float32).at[jnp.where(started, rid_started, outcomes.shape[0])].set(
        rolls.difficulty, mode="drop").at[0].set(roll0.difficulty)
    goal = jnp.zeros(outcomes.shape + (2,)).at[jnp.where(started, rid_started, outcomes.shape[0])].set(
        rolls.goal_xy, mode="drop").at[0].set(roll0.goal_xy)
    return edges, samples, RolloutRecord(outcomes, comp, diff, goal, end_t, walked), s

  shard = env_sharding(cfg.num_envs)

  @jax.jit
  def run_chunk(key):
    # envs are independent: sharding their keys over the devices' "envs" axis lets XLA run
    # each device's per-env work locally (the same program and results on 1 or N devices)
    keys = jax.lax.with_sharding_constraint(jax.random.split(key, cfg.num_envs), shard)
    s, roll0 = jax.vmap(fresh, (0, None))(keys, 0)
    n_r = cfg.replans_per_chunk + 1
    tables = (jnp.zeros((n_envs, n_r), jnp.int32), jnp.zeros((n_envs, n_r), jnp.float32),
              jnp.zeros((n_envs, n_r), jnp.float32))
    (s, tables), (edges, samples, rolls, started) = jax.lax.scan(
        replan_period, (s, tables), jnp.arange(1, cfg.replans_per_chunk + 1))
    env_major = lambda t: jax.tree.map(lambda x: jnp.swapaxes(x, 0, 1), t)  # (replans, envs) -> (envs, replans)
    return jax.vmap(finish)(s, tables, env_major(edges), env_major(samples), env_major(rolls), env_major(started),
                            roll0)

  def label_env(edges: EdgeRecord, samples: Sample, rolls: RolloutRecord):
    flat = jax.tree.map(lambda x: x.reshape((-1,) + x.shape[2:]), edges)

    def one(a, b, t_plan, rid):
      ok = samples.valid & (samples.rid == rid)
      return (ED.edge_traversal_cost(samples.xy, samples.cost, samples.time, ok, a, b, t_plan, e_cfg),
              ED.edge_effort(samples.xy, samples.energy, samples.tracking, samples.time, ok, a, b, t_plan, e_cfg))

    c, eff = jax.vmap(one)(flat.a, flat.b, flat.t_plan, flat.rid)
    out = rolls.outcome[flat.rid]
    keep = flat.valid & c.keep & (out != RUNNING) & (out != NONFINITE)
    return {"keep": keep, "label": c.label, "cost": c.cost, "n_samples": c.n_samples, "outcome": out,
            "energy": eff.energy_per_m, "tracking": eff.tracking,
            "component": rolls.component[flat.rid], "difficulty": rolls.difficulty[flat.rid]}

  @jax.jit
  def label(edges, samples, rolls):
    return jax.lax.map(lambda x: label_env(*x), (edges, samples, rolls), batch_size=min(cfg.num_envs, 64))

  parts = {"fresh": fresh, "lidar_batch": lidar_batch, "plan": plan, "control": control}
  return Collector(cfg, scene, graph, dist, run_chunk, label, parts)


def _first_keys(chunk_key, num_envs: int) -> jax.Array:
  """(envs, 4) keys of every env's rollout 0 in the chunk run with ``chunk_key``: terrain, yaw,
  goal, next (keep in step with run_chunk and fresh)."""
  return jax.vmap(lambda k: jax.random.split(k, 4))(jax.random.split(chunk_key, num_envs))


def first_terrain_keys(chunk_key, num_envs: int) -> jax.Array:
  """The keys ``T.sample_terrain`` draws rollout 0's terrain of every env from, in the chunk
  run with ``chunk_key``."""
  return _first_keys(chunk_key, num_envs)[:, 0]


def first_terrain(col: Collector, chunk_key, env: int) -> T.HeightField:
  """The terrain of rollout 0 of ``env`` in the chunk run with ``chunk_key`` (for rendering)."""
  return T.sample_terrain(first_terrain_keys(chunk_key, col.cfg.num_envs)[env], col.dist).heightfield


def first_goal(col: Collector, chunk_key, env: int) -> jax.Array:
  """The goal (x, y) of rollout 0 of ``env`` in the chunk run with ``chunk_key``."""
  return col.graph.nodes[GR.sample_goal(_first_keys(chunk_key, col.cfg.num_envs)[env, 2], col.graph)]


def chunk_examples(col: Collector, edges: EdgeRecord, lab: dict, rolls: RolloutRecord, chunk: int) -> dict:
  """The kept examples of one chunk as NumPy arrays (the dataset's fields, see README)."""
  g = col.cfg.edges.grid
  flat = {k: np.asarray(v).reshape((col.cfg.num_envs, -1) + np.asarray(v).shape[3:])
          for k, v in edges._asdict().items()}
  lab = {k: np.asarray(v) for k, v in lab.items()}
  keep = lab["keep"]
  env_idx = np.broadcast_to(np.arange(col.cfg.num_envs)[:, None], keep.shape)
  n_r = col.cfg.replans_per_chunk + 1
  names = np.asarray(col.dist.family_names)
  comp = lab["component"][keep]
  out = {
      "heights": flat["heights"][keep].reshape(-1, g, g), "counts": flat["counts"][keep].reshape(-1, g, g),
      "label": lab["label"][keep].astype(np.float32), "cost": lab["cost"][keep].astype(np.float32),
      "energy": lab["energy"][keep].astype(np.float32), "tracking": lab["tracking"][keep].astype(np.float32),
      "lookahead": flat["lookahead"][keep].astype(np.int32), "distance": flat["distance"][keep].astype(np.float32),
      "n_points": flat["n_points"][keep].astype(np.int32), "n_samples": lab["n_samples"][keep].astype(np.int32),
      "family": names[comp], "component": comp.astype(np.int32),
      "difficulty": lab["difficulty"][keep].astype(np.float32),
      "rollout": ((chunk * col.cfg.num_envs + env_idx[keep]) * n_r + flat["rid"][keep]).astype(np.int64),
      "edge_a": flat["a"][keep].astype(np.float32), "edge_b": flat["b"][keep].astype(np.float32),
      "edge_id": flat["edge_id"][keep].astype(np.int32), "t_plan": flat["t_plan"][keep].astype(np.float32),
      "outcome": lab["outcome"][keep].astype(np.int32),
  }
  return out


def save_labelled(col: Collector, out_dir, chunk: int, edges: EdgeRecord, samples, rolls: RolloutRecord):
  """Labels one chunk's edges and writes its kept examples (with the chunk's rollout outcome
  counts) atomically as ``out_dir/chunk_<chunk>.npz``; returns (its EdgeBatch, the counts)."""
  from superedge_jax import dataset as DS
  from superedge_jax.synthetic import EdgeBatch
  lab = col.label(edges, samples, rolls)
  ex = chunk_examples(col, edges, lab, rolls, chunk)
  counts = rollout_counts(rolls, edges)
  batch = EdgeBatch(*[ex.pop(k) for k in EdgeBatch._fields])
  DS.save_chunk(out_dir, chunk, batch, **ex, rollout_outcomes=np.array([counts[n] for n in OUTCOMES]))
  return batch, counts


def rollout_counts(rolls: RolloutRecord, edges: EdgeRecord) -> dict:
  """Outcome counts of the rollouts of one chunk (rollout slots never started are skipped:
  ``edges`` tells which were, since every started rollout planned at least once)."""
  out = np.asarray(rolls.outcome)
  used = np.zeros(out.shape, bool)
  rid = np.asarray(edges.rid).reshape(out.shape[0], -1)
  used[np.arange(out.shape[0])[:, None], rid] = True
  return {name: int(((out == code) & used).sum()) for code, name in enumerate(OUTCOMES)}


def resident_mb():
  """This process's resident memory now (MB, from /proc/self/statm), None where unavailable."""
  try:
    import os
    with open("/proc/self/statm") as f:
      return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
  except (OSError, ValueError, IndexError):
    return None


def collect(col: Collector, out_dir, num_chunks: int, seed: int = 0, progress: bool = True, log=print,
            process_index: int = None, process_count: int = None) -> dict:
  """Runs chunks ``0 .. num_chunks-1`` into ``out_dir`` (one ``chunk_NNNNN.npz`` each, written
  atomically), skipping chunks already there: a re-run after an interrupt resumes.

  Several processes (hosts, after ``jax.distributed.initialize``; by default
  ``jax.process_index()`` of ``jax.process_count()``) share one ``out_dir``: process ``i``
  runs the chunks ``c`` with ``c % count == i`` on its local devices. Chunk keys depend on
  the seed and the chunk index only, so the dataset is the same for any number of
  processes and devices. Process ``i > 0`` writes its run log as ``collect.<i>.json``."""
  import json
  import time
  from pathlib import Path

  from superedge_jax import dataset as DS
  if int(num_chunks) < 1:
    raise ValueError(f"collect num_chunks must be >= 1, got {num_chunks}")
  out_dir = Path(out_dir)
  out_dir.mkdir(parents=True, exist_ok=True)
  pi = jax.process_index() if process_index is None else int(process_index)
  pc = jax.process_count() if process_count is None else int(process_count)
  if not 0 <= pi < pc:
    raise ValueError(f"collect process_index={pi} must be in [0, process_count={pc})")
  root = jax.random.key(int(seed))
  mine = [c for c in range(int(num_chunks)) if c % pc == pi]
  todo = [c for c in mine if not DS.chunk_file(out_dir, c).exists()]
  log(f"collect: {len(mine) - len(todo)} of this process's {len(mine)} chunks (of {num_chunks}) already in {out_dir}")
  bar = None
  if progress:
    from tqdm import tqdm
    bar = tqdm(total=len(todo), desc="collect chunks", unit="chunk")
  stats = []
  # each chunk's wall time (run, labels and write; a run's first chunk includes the compile), kept
  # across resumed runs, outside the chunks so that the same seed gives the same files
  times_file = out_dir / ("chunk_times.json" if pi == 0 else f"chunk_times.{pi}.json")
  chunk_times = json.loads(times_file.read_text()) if times_file.exists() else {}
  for c in todo:
    t0 = time.perf_counter()
    edges, samples, rolls, _ = col.run_chunk(jax.random.fold_in(root, c))
    batch, counts = save_labelled(col, out_dir, c, edges, samples, rolls)
    dt = time.perf_counter() - t0
    st = {"chunk": c, "examples": int(batch.label.size), "positives": int(batch.label.sum()), "wall_s": dt,
          "rollouts": counts, "rss_mb": resident_mb()}
    stats.append(st)
    chunk_times[str(c)] = dt
    DS.write_json(times_file, chunk_times)  # after every chunk: a killed run keeps its chunks' times
    if bar is not None:
      bar.update(1)
      bar.set_postfix(examples=st["examples"], pos=st["positives"])
  if bar is not None:
    bar.close()
  meta = {"num_chunks": int(num_chunks), "seed": int(seed), "terrain": col.dist.name,
          "families": list(col.dist.family_names), "outcomes": list(OUTCOMES),
          "config": dataclasses.asdict(col.cfg), "process": [pi, pc], "this_run": stats}
  name = "collect.json" if pi == 0 else f"collect.{pi}.json"
  DS.write_json(out_dir / name, meta, default=str)
  return meta


def chunk_seconds(out_dir) -> float:
  """The wall time the chunks now in ``out_dir`` took to collect, by whichever run (or
  process) wrote them (``chunk_times*.json``); chunks without a recorded time count 0."""
  import json
  from pathlib import Path

  from superedge_jax import dataset as DS
  out_dir = Path(out_dir)
  present = {str(int(p.stem[len("chunk_"):])) for p in DS.chunk_paths(out_dir)}  # chunk_00012 -> "12"
  times = {}
  for f in sorted(out_dir.glob("chunk_times*.json")):
    times.update(json.loads(f.read_text()))
  return float(sum(v for k, v in times.items() if k in present))


def config_from_dict(c) -> CollectConfig:
  """A :class:`CollectConfig` from a nested dict / ConfigDict with sections ``collect``,
  ``lidar``, ``memory``, ``edges``, ``graph``, ``tracker``, ``fall`` (see
  ``experiments/configs/collect.py``); unknown keys raise, naming the key."""
  sections = {"lidar": LI.LidarConfig, "memory": ME.MemoryConfig, "edges": ED.EdgeConfig,
              "graph": GR.GraphConfig, "tracker": TR.TrackerConfig, "fall": F.FallConfig}

  def build(cls, d, where):
    d = dict(d)
    known = {f.name for f in dataclasses.fields(cls)}
    bad = sorted(set(d) - known)
    if bad:
      raise ValueError(f"unknown config key {where}.{bad[0]}; known: {sorted(known)}")
    return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})

  kw = {name: build(cls, c[name], name) for name, cls in sections.items() if name in c}
  return build(CollectConfig, {**dict(c["collect"]), **kw}, "collect")
