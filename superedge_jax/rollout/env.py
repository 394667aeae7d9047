"""The rollout env of the collection loop: static data, a named state, and the steps of the
paper's Algorithm 1 as pure methods.

In: a locomotion policy ``obs (45,) -> action (12,)``, a planner (:data:`Planner`: the naive
length-optimal one, :func:`naive_planner`, or SuperEdge's lazy one from
``superedge_jax.planning.risk.superedge_planner``), a terrain distribution and a
:class:`superedge_jax.rollout.collect.CollectConfig`. Out, per env: :class:`EnvState` after each step,
and the records a chunk is labelled from: :class:`EdgeRecord` (one per replan and look-ahead
edge), :class:`Sample` (one per sample period) and :class:`RolloutRecord` (one per rollout).

:class:`RolloutEnv` holds only static data (scene, graph, terrain distribution, config,
policy, planner), in the style of MuJoCo Playground's locomotion envs: ``reset(key, rid)``
draws a fresh rollout, ``plan`` replans one env and turns the first K edges into edge
height fields, ``control_step`` runs pursuit, policy, physics and the end rules for one
env, ``sample`` records a sample period, ``observe`` puts a sensor's returns into its point
memory; every step is one env's. The nested scans over these steps, and the sensors' ray
casting of all envs at once (the pooled caster casts all envs' rays together), are in
``superedge_jax.rollout.loop``.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable, NamedTuple, Protocol, Tuple

import jax
import jax.numpy as jnp
from flax import struct
from mujoco import mjx

from superedge_jax.perception import edges
from superedge_jax.rollout.config import CollectConfig
from superedge_jax.sim import effort
from superedge_jax.planning import graph as planning_graph
from superedge_jax.perception import lidar
from superedge_jax.perception import memory as perception_memory
from superedge_jax.planning import planner as graph_search
from superedge_jax.sim import scene as sim_scene
from superedge_jax.sim import terrain
from superedge_jax.planning import tracker
from superedge_jax.data.batch import FELL, GOAL, NO_ROUTE, NONFINITE, RUNNING, STUCK, TIMEOUT
from superedge_jax.sim.locomotion import env
from superedge_jax.sim.locomotion import fall
from superedge_jax.sim.scene import anymal_c


@struct.dataclass
class EnvState:
  """One env's rollout state (batched with a leading env axis under ``vmap``)."""

  data: mjx.Data
  hdata: jax.Array  # (rows*cols,) this rollout's terrain as MuJoCo hfield data
  last_act: jax.Array  # (12,)
  command: jax.Array  # (3,)
  memory: perception_memory.PointMemory
  path_xy: jax.Array  # (L, 2)
  path_valid: jax.Array  # (L,)
  path_nodes: (
      jax.Array
  )  # (L,) int32 the current plan's nodes, -1 padded (the planner's ``previous``)
  goal: jax.Array  # () goal node
  # (E,) the planner's per-edge judgement kept across replans (risk.superedge_plan's belief;
  # NaN: never judged)
  edge_belief: jax.Array
  turn_backs: jax.Array  # () int32 replans of this rollout whose route turned against the last
  time: jax.Array  # () rollout time, s
  alive: jax.Array  # () bool: the rollout is running
  fell_now: jax.Array  # () bool: fell since the last sample
  outcome: jax.Array  # () int32 outcome code of the current rollout
  rid: jax.Array  # () int32 rollout index within the chunk
  stuck: tracker.StuckState
  walked: jax.Array  # () distance walked in this rollout, m
  energy: jax.Array  # () actuators' mechanical energy since the last sample, J
  track: jax.Array  # () time integral of the speed-tracking error since the last sample, m
  key: jax.Array


class EdgeRecord(NamedTuple):
  """One look-ahead edge of one replan of one env."""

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
  heights_true: (
      jax.Array
  )  # (G, G) the terrain itself over the edge's region, same grid and reference
  # the planner's records (NaN where it keeps no judgement): the p it holds for this edge after
  # the replan, and for the last plan's first edge (the route it may leave) that edge's p and
  # point count now, the same for every look-ahead edge of the replan
  p_held: jax.Array = None
  left_p: jax.Array = None
  left_points: jax.Array = None


class Sample(NamedTuple):
  """One sample period of one env."""

  xy: jax.Array
  cost: jax.Array
  time: jax.Array
  rid: jax.Array
  valid: jax.Array
  qpos: jax.Array  # (19,) with cfg.trace, else (0,)
  energy: jax.Array  # actuators' mechanical energy over the sample period, J (effort.py)
  tracking: jax.Array  # mean speed-tracking error over the sample period, m/s


class RolloutRecord(NamedTuple):
  """One rollout of one env: how it ended and on which terrain."""

  outcome: jax.Array
  component: jax.Array
  difficulty: jax.Array
  goal_xy: jax.Array
  end_time: jax.Array  # rollout time at its end, s (at the chunk's end for a running one)
  walked: jax.Array  # distance walked, m


class Planner(Protocol):
  """One replan of one robot: ``(plan, evaluations, belief)``. ``previous`` is the last plan's
  nodes (-1 padded; all -1 before the first plan, None outside a rollout); ``params`` the
  planner's data (the rollout env's ``planner_params``: a classifier's weights, None for a
  planner without any); ``belief`` the (E,) per-edge judgement it keeps across replans, given
  back updated; ``terrain`` the rollout's height field (for a privileged planner);
  ``turn_backs`` how often this rollout's route has turned back so far (:func:`turned_back`);
  ``evaluations`` the number of edges it judged (0 for the naive one)."""

  def __call__(
      self,
      graph: planning_graph.Graph,
      memory: perception_memory.PointMemory,
      xy,
      ref_z,
      start,
      goal,
      max_path_len: int,
      previous=None,
      params=None,
      belief=None,
      terrain=None,
      turn_backs=None,
  ) -> Tuple[graph_search.Plan, jax.Array, jax.Array]:
    ...


def naive_planner(
    graph: planning_graph.Graph,
    memory: perception_memory.PointMemory,
    xy,
    ref_z,
    start,
    goal,
    max_path_len: int,
    previous=None,
    params=None,
    belief=None,
    terrain=None,
    turn_backs=None,
):
  """A* on the edge lengths: the planner of data collection."""
  del memory, xy, ref_z, previous, params, terrain, turn_backs
  return (
      graph_search.astar(graph, start, goal, graph.edge_length, max_path_len=max_path_len),
      jnp.int32(0),
      belief,
  )


# a new plan whose first edge's direction has a cosine below this with the last plan's turned back
TURN_BACK_COSINE = -0.5


def turned_back(old_xy, old_valid, new_xy, new_valid) -> jax.Array:
  """() bool: the new plan's first edge points against the last plan's (cosine below
  :data:`TURN_BACK_COSINE`; False where either has no edge): a turn-back, as
  ``navigation.records.route_stats`` counts them."""
  unit = lambda xy: (xy[1] - xy[0]) / jnp.maximum(jnp.linalg.norm(xy[1] - xy[0]), 1e-9)
  both = old_valid[1] & new_valid[1]
  return both & (jnp.dot(unit(old_xy), unit(new_xy)) < TURN_BACK_COSINE)


def control_dt(scene_cfg: sim_scene.SceneConfig = None) -> float:
  """Seconds per control step: the locomotion env's physics substeps times the scene's timestep."""
  return env.EnvConfig().n_substeps * (scene_cfg or sim_scene.SceneConfig()).timestep


def yaw_of(quat):
  """Heading (rad) of a (w, x, y, z) quaternion."""
  w, x, y, z = quat[0], quat[1], quat[2], quat[3]
  return jnp.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


@dataclasses.dataclass(frozen=True)
class RolloutEnv:
  """Static data of the collection's rollouts; its methods are pure functions of the state."""

  cfg: CollectConfig  # validated
  scene: sim_scene.Scene
  graph: planning_graph.Graph
  dist: terrain.TerrainDistribution
  policy: Callable
  planner: Planner
  loco: env.AnymalJoystick  # observation, fall rule, action scale and substeps
  template: mjx.Data  # an empty MJX state on this process's device
  default_joints: jax.Array  # (12,) standing joint targets
  q_stand: jax.Array  # (19,) standing qpos
  # the planner's data (a pytree), e.g. the SuperEdge classifier's weights
  planner_params: Any = None

  @classmethod
  def create(
      cls,
      policy: Callable,
      cfg,
      dist: terrain.TerrainDistribution,
      scene_cfg: sim_scene.SceneConfig,
      planner: Planner = naive_planner,
      planner_params: Any = None,
  ) -> "RolloutEnv":
    scene = sim_scene.build_scene(scene_cfg)
    sim_scene.check_distribution(dist, scene.cfg)
    template = jax.device_put(mjx.make_data(scene.mjx_model, device=jax.local_devices()[0]))
    return cls(
        cfg,
        scene,
        planning_graph.build_graph(tuple(dist.size), cfg.graph),
        dist,
        policy,
        planner,
        env.AnymalJoystick(scene, env.EnvConfig(fall=cfg.fall)),
        template,
        jnp.asarray(anymal_c.STANDING_JOINTS, jnp.float32),
        jnp.asarray(scene.qpos_standing, jnp.float32),
        planner_params,
    )

  # -- static sizes ---------------------------------------------------------------------------
  @property
  def ctrl_dt(self) -> float:
    return control_dt(self.scene.cfg)

  @property
  def n_lidar(self) -> int:  # scan periods per replan period
    return self.cfg.control_per_replan // self.cfg.lidar_every

  @property
  def n_sample(self) -> int:  # sample periods per lidar period
    return self.cfg.lidar_every // self.cfg.sample_every

  @property
  def floor(self) -> float:  # bottom of the height field's side walls
    return self.scene.cfg.z_min - self.scene.cfg.base_depth

  def terrain_of(self, s: EnvState) -> terrain.HeightField:
    return fall.heightfield_from_hdata(s.hdata, self.scene.cfg)

  # -- the steps ------------------------------------------------------------------------------
  def reset(self, key, rid) -> Tuple[EnvState, RolloutRecord]:
    """A fresh rollout: terrain from the distribution, the robot standing at the centre with a
    random heading, a random goal on the border, an empty memory."""
    k_t, k_yaw, k_goal, k_next = jax.random.split(key, 4)
    t = terrain.sample_terrain(k_t, self.dist)  # keep in step with collect.first_terrain_keys()
    hd = sim_scene.hfield_data(t.heightfield.data, self.scene.cfg)
    yaw = jax.random.uniform(k_yaw, minval=-jnp.pi, maxval=jnp.pi)
    ground = terrain.height_at(t.heightfield, 0.0, 0.0)
    q = self.q_stand.at[0:2].set(0.0).at[2].set(ground + anymal_c.STANDING_HEIGHT + 0.02)
    q = q.at[3:7].set(jnp.array([jnp.cos(yaw / 2), 0.0, 0.0, jnp.sin(yaw / 2)]))
    # the body and geom poses only: the first control step's mjx.step runs the whole forward
    # pass (contacts, constraints, solver) from qpos, qvel and ctrl alone, so a full
    # mjx.forward here changed no result and put a second forward pass in the program
    d = sim_scene.kinematics(
        sim_scene.with_terrain(self.scene.mjx_model, hd),
        self.template.replace(qpos=q, ctrl=self.default_joints),
    )
    goal = planning_graph.sample_goal(k_goal, self.graph)
    L = self.cfg.max_path_len
    st = EnvState(
        data=d,
        hdata=hd,
        last_act=jnp.zeros(12),
        command=jnp.zeros(3),
        memory=perception_memory.init_memory(self.cfg.memory),
        path_xy=jnp.zeros((L, 2)),
        path_valid=jnp.zeros((L,), bool),
        path_nodes=jnp.full((L,), -1, jnp.int32),
        goal=goal,
        edge_belief=jnp.full((self.graph.num_edges,), jnp.nan, jnp.float32),
        turn_backs=jnp.int32(0),
        time=jnp.float32(0),
        alive=jnp.bool_(True),
        fell_now=jnp.bool_(False),
        outcome=jnp.int32(RUNNING),
        rid=jnp.asarray(rid, jnp.int32),
        stuck=tracker.init_stuck(jnp.zeros(2)),
        walked=jnp.float32(0),
        energy=jnp.float32(0),
        track=jnp.float32(0),
        key=k_next,
    )
    return st, RolloutRecord(
        jnp.int32(RUNNING),
        t.component,
        t.difficulty,
        self.graph.nodes[goal],
        jnp.float32(0),
        jnp.float32(0),
    )

  def next_key(self, s: EnvState) -> Tuple[EnvState, jax.Array]:
    """One env: its state with the next key, and the key of this scan period's sensors."""
    k, k_scan = jax.random.split(s.key)
    return s.replace(key=k), k_scan

  def observe(self, s: EnvState, scan: lidar.Scan) -> EnvState:
    """One env: a sensor's returns (``lidar.Scan``) into its point memory, while it is alive."""
    mem = perception_memory.insert(s.memory, scan.points, scan.valid & s.alive, self.cfg.memory)
    return s.replace(memory=mem)

  def plan(self, s: EnvState) -> Tuple[EnvState, EdgeRecord]:
    """Replans one env; its first K edges become edge height fields from the memory."""
    K, e_cfg = self.cfg.lookahead_edges, self.cfg.edges
    xy = s.data.qpos[:2]
    hf = self.terrain_of(s)
    start = planning_graph.nearest_node(self.graph, xy)
    p, n_eval, belief = self.planner(
        self.graph,
        s.memory,
        xy,
        s.data.qpos[2],
        start,
        s.goal,
        self.cfg.max_path_len,
        s.path_nodes,
        self.planner_params,
        s.edge_belief,
        hf,
        s.turn_backs,
    )
    # the planner found no acceptable route: the rollout ends here, as "no_route"
    no_route = s.alive & ~p.found if self.cfg.end_without_route else jnp.bool_(False)
    alive = s.alive & ~no_route
    valid = p.nodes >= 0
    path_xy = self.graph.nodes[jnp.maximum(p.nodes, 0)]
    a, b = path_xy[:K], path_xy[1 : K + 1]
    ok = valid[1 : K + 1] & alive
    ref_z = s.data.qpos[2]
    fields = jax.vmap(
        lambda aa, bb: edges.edge_heightfield(s.memory.points, s.memory.valid, aa, bb, ref_z, e_cfg)
    )(a, b)
    dist_k = jax.vmap(lambda aa, bb: edges.segment_distance(xy[None], aa, bb)[0])(a, b)
    true = jax.vmap(lambda aa, bb: edges.true_heightfield(hf, aa, bb, ref_z, e_cfg))(a, b)
    # the last plan's first edge ahead of the robot now (its route's next edge): p and points
    prev_nodes = s.path_nodes
    at = prev_nodes[:-1] == start
    i_left = jnp.where(jnp.any(at), jnp.argmax(at), 0)
    prev_edges = graph_search.path_edges(self.graph, prev_nodes)
    left = prev_edges[i_left]
    la, lb = self.graph.nodes[start], self.graph.nodes[jnp.maximum(prev_nodes[i_left + 1], 0)]
    left_pts = (
        edges.edge_heightfield(s.memory.points, s.memory.valid, la, lb, ref_z, e_cfg).n_points
        if self.cfg.route_records
        else jnp.int32(-1)
    )
    nan = jnp.float32(jnp.nan)
    held = lambda e: jnp.where(e >= 0, belief[jnp.maximum(e, 0)], nan)
    rec = EdgeRecord(
        heights=fields.heights.astype(jnp.float16),
        counts=fields.counts.astype(jnp.float16),
        a=a,
        b=b,
        edge_id=p.edges[:K],
        n_points=fields.n_points,
        distance=dist_k,
        t_plan=jnp.broadcast_to(s.time, (K,)),
        rid=jnp.broadcast_to(s.rid, (K,)),
        lookahead=jnp.arange(K, dtype=jnp.int32),
        valid=ok,
        evaluations=jnp.broadcast_to(n_eval * s.alive, (K,)),
        heights_true=true.astype(jnp.float16),
        p_held=held(p.edges[:K]),
        left_p=jnp.broadcast_to(held(left), (K,)),
        left_points=jnp.broadcast_to(jnp.where(left >= 0, left_pts, -1), (K,)),
    )
    s = s.replace(
        path_xy=path_xy,
        path_valid=valid & p.found,
        path_nodes=p.nodes,
        edge_belief=belief,
        turn_backs=s.turn_backs
        + (alive & turned_back(s.path_xy, s.path_valid, path_xy, valid & p.found)),
        alive=alive,
        outcome=jnp.where(no_route, NO_ROUTE, s.outcome).astype(jnp.int32),
    )
    return s, rec

  def control_step(self, s: EnvState, model: mjx.Model = None) -> EnvState:
    """One control step of one env: pure pursuit, policy, MJX substeps, the end rules. An
    ended rollout stays frozen (its final pose and outcome) until the next replan. ``model``:
    the MJX model to step (default the scene's; ``rollout.replay`` passes one with this
    replay's friction and mass)."""
    cfg, d, loco = self.cfg, s.data, self.loco
    pose = jnp.stack([d.qpos[0], d.qpos[1], yaw_of(d.qpos[3:7])])
    cmd = tracker.pure_pursuit(pose, s.path_xy, s.path_valid, cfg.tracker)
    command = jnp.array([cmd.forward, 0.0, cmd.yaw_rate]) * jnp.any(s.path_valid)
    k, k_obs = jax.random.split(s.key)
    act = self.policy(
        env.observation(d, s.last_act, command, self.default_joints, k_obs, loco.cfg.obs_noise)
    )
    m = sim_scene.with_terrain(self.scene.mjx_model if model is None else model, s.hdata)
    d2 = sim_scene.step_n(
        m, d.replace(ctrl=self.default_joints + loco.cfg.action_scale * act), loco.cfg.n_substeps
    )
    t2 = s.time + self.ctrl_dt
    finite = jnp.all(jnp.isfinite(d2.qpos)) & jnp.all(jnp.isfinite(d2.qvel))
    # a blown-up step is not kept: the env holds its last finite state until it resets
    d2 = jax.tree.map(lambda a, b: jnp.where(finite, a, b), d2, d)
    fell = loco.fallen(self.terrain_of(s), d2) & finite
    reached = (
        tracker.goal_reached(d2.qpos[:2], self.graph.nodes[s.goal], cfg.tracker.goal_tolerance)
        & finite
    )
    stuck_state, stuck = tracker.update_stuck(
        s.stuck, d2.qpos[:2], t2, cfg.stuck_progress, cfg.stuck_window_s
    )
    # on the control step whose nominal time reaches the timeout: the float32 sum of ctrl_dt's
    # drifts (30 steps of 0.02 s can sum to just under 0.6), and a timeout at the chunk's length
    # that missed its last step left the rollout running, its edges unlabelled
    timeout = t2 >= cfg.rollout_timeout_s - 0.5 * self.ctrl_dt
    outcome = jnp.select(
        [~finite, fell, reached, stuck, timeout], [NONFINITE, FELL, GOAL, STUCK, TIMEOUT], RUNNING
    ).astype(jnp.int32)
    new = s.replace(
        data=d2,
        last_act=act,
        command=command,
        time=t2,
        stuck=stuck_state,
        key=k,
        walked=s.walked + jnp.linalg.norm(d2.qpos[:2] - d.qpos[:2]),
        energy=s.energy + effort.mechanical_power(d2) * self.ctrl_dt,
        track=s.track + effort.tracking_error(d2, command) * self.ctrl_dt,
        alive=outcome == RUNNING,
        fell_now=s.fell_now | fell,
        outcome=outcome,
    )
    return jax.tree.map(lambda n, o: jnp.where(s.alive, n, o), new, s.replace(key=k))

  def sample(self, s: EnvState, was_alive) -> Tuple[EnvState, Sample]:
    """Records one sample period of one env; the sample at which its rollout ended (was alive,
    is not now) carries the failure's cost."""
    e_cfg = self.cfg.edges
    ended_stuck = was_alive & (s.outcome == STUCK)
    cost = jnp.where(s.fell_now, e_cfg.fall_cost, jnp.where(ended_stuck, e_cfg.stuck_cost, 0.0))
    sample_s = self.cfg.sample_every * self.ctrl_dt
    rec = Sample(
        s.data.qpos[:2],
        cost,
        s.time,
        s.rid,
        was_alive & (s.outcome != NONFINITE),
        s.data.qpos if self.cfg.trace else jnp.zeros((0,)),
        s.energy,
        s.track / sample_s,
    )
    return s.replace(fell_now=jnp.bool_(False), energy=jnp.float32(0), track=jnp.float32(0)), rec
