"""The collection loop over a :class:`superedge_jax.rollout.env.RolloutEnv`: nested scans of its
steps, the resets, the chunk's records, and the labels.

In: a ``RolloutEnv`` and a chunk key. Out: :func:`run_chunk` gives, per env (leading axis),
the chunk's :class:`EdgeRecord` (replans, K), :class:`Sample` (sample periods),
:class:`RolloutRecord` (rollout slots) and the final :class:`EnvState`; :func:`label_chunk`
turns those into per-edge labels (traversal cost, energy, tracking, outcome). The loop is
static-shaped (no ``lax.cond`` under ``vmap``)::

  replan period (scan, replans_per_chunk times):
    reset the envs whose rollout ended (every env draws and keeps the draw where its rollout
      ended, or, with reset_fraction > 0, only those envs draw, in blocks)
    scan period (scan, control_per_replan / lidar_every times):
      lidar and / or depth-camera step of every env (batch level) -> point memory
      first scan period only (a batch-level ``lax.cond``): plan every env
      sample period (scan per env, lidar_every / sample_every times):
        control steps (scan, sample_every times), then one sample
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from superedge_jax.perception import cameras
from superedge_jax.perception import edges as perception_edges
from superedge_jax.perception import lidar
from superedge_jax.data.batch import EdgeLabels
from superedge_jax.planning import risk
from superedge_jax.data.batch import NONFINITE, RUNNING
from superedge_jax.rollout import blame as rollout_blame
from superedge_jax.rollout.env import EdgeRecord, EnvState, RolloutEnv, RolloutRecord, Sample


class RolloutTables(NamedTuple):
  """One env's rollout tables over a chunk, indexed by rollout id (one slot per replan + 1)."""

  outcome: jax.Array  # int32: how each rollout ended (``data.batch.OUTCOMES``)
  end_time: jax.Array  # float32: its end time, s
  walked: jax.Array  # float32: the distance it walked, m


def scan_all(env: RolloutEnv, s: EnvState, j=0) -> EnvState:
  """Every env's scan into its point memory (``s`` batched over envs) at scan period ``j`` of
  the replan period: the lidar's, the depth cameras' (on the periods ``cfg.cameras.every``
  divides: a batch-level cond) or both, as ``cfg.sensors`` says. The rays of all envs are
  cast at the batch level (``method="pooled"`` casts them together); each env keeps its own
  returns (``RolloutEnv.observe``)."""
  cfg = env.cfg
  s, k_scan = jax.vmap(env.next_key)(s)
  hfs = jax.vmap(env.terrain_of)(s)
  pos, quat = s.data.qpos[:, :3], s.data.qpos[:, 3:7]
  observe = jax.vmap(env.observe)
  if cfg.sensors in ("lidar", "both"):
    s = observe(s, lidar.scan_batch(k_scan, hfs, pos, quat, cfg.lidar, env.floor))
  if cfg.sensors in ("cameras", "both"):
    k_cam = jax.vmap(lambda k: jax.random.fold_in(k, 1))(k_scan)
    frame = lambda x: observe(x, cameras.frame_batch(k_cam, hfs, pos, quat, cfg.cameras, env.floor))
    every = cfg.cameras.every
    s = frame(s) if every == 1 else jax.lax.cond(j % every == 0, frame, lambda x: x, s)
  return s


def sample_periods(env: RolloutEnv, s: EnvState):
  """Every env's sample periods of one lidar period: ``(s, Sample (envs, n_sample))``."""

  def control_steps(c):
    return jax.lax.scan(
        lambda x, _: (env.control_step(x), None), c, None, length=env.cfg.sample_every
    )[0]

  def sample_period(c, _):
    was_alive = c.alive | c.fell_now
    return env.sample(control_steps(c), was_alive)

  return jax.vmap(lambda x: jax.lax.scan(sample_period, x, None, length=env.n_sample))(s)


def replan_period(env: RolloutEnv, s: EnvState, after_plan=None):
  """All envs, one replan period of ``n_lidar`` lidar periods: ``(s, (edges, samples))``.

  Each lidar period scans at the batch level, then walks its sample periods per env; the
  first one plans between the two, on the memory including its scan. One scan over the
  lidar periods with the plan under a batch-level cond (one predicate for all envs: a branch,
  not a select) puts the lidar and control steps in the program once. ``after_plan(s,
  edges) -> (s, edges)``, where given, runs right after the plan (``rollout.replay`` shares
  one plan between replays there)."""
  plan_all = lambda s: risk.plan_envs(env.plan, (s,), env.cfg.plan_batch)
  if after_plan is not None:
    plan_all = lambda s, plan=plan_all: after_plan(*plan(s))

  def lidar_period(c, j):
    s, edges = c
    s = scan_all(env, s, j)
    s, edges = jax.lax.cond(j == 0, plan_all, lambda x: (x, edges), s)
    s, samples = sample_periods(env, s)
    return (s, edges), samples

  edges0 = jax.tree.map(lambda x: jnp.zeros(x.shape, x.dtype), jax.eval_shape(plan_all, s)[1])
  (s, edges), samples = jax.lax.scan(lidar_period, (s, edges0), jnp.arange(env.n_lidar))
  samples = jax.tree.map(
      lambda x: jnp.swapaxes(x, 0, 1), samples
  )  # (envs, lidar periods, samples, ...)
  return s, (edges, samples)


def _fresh_for(env: RolloutEnv, s: EnvState, i):  # env s's next rollout, drawn at replan i
  return env.reset(jax.random.fold_in(s.key, i), s.rid + 1)


def reset_every_env(env: RolloutEnv, s: EnvState, i):
  """Every env draws its next rollout at replan ``i``; kept where its rollout ended."""
  st_new, roll_new = jax.vmap(lambda x: _fresh_for(env, x, i))(s)
  keep = jax.vmap(lambda e, n, o: jax.tree.map(lambda a, b: jnp.where(e, a, b), n, o))
  return keep(~s.alive, st_new, s), roll_new


def reset_ended_envs(env: RolloutEnv, s: EnvState, i, block: int):
  """Only the envs whose rollout ended draw, ``block`` at a time (a batch-level while loop);
  the same states as :func:`reset_every_env` where it matters."""
  n_envs = s.alive.shape[0]
  ended = ~s.alive
  n_blocks = -(-n_envs // block)
  order = jnp.nonzero(ended, size=n_blocks * block, fill_value=n_envs)[0]  # ended envs first
  count = jnp.sum(ended)
  one = jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape[1:], x.dtype), s)
  _, roll_shape = jax.eval_shape(lambda x: _fresh_for(env, x, jnp.int32(0)), one)
  roll0 = jax.tree.map(lambda x: jnp.zeros((n_envs,) + x.shape, x.dtype), roll_shape)

  def body(c):
    j, s, roll = c
    idx = jax.lax.dynamic_slice(order, (j * block,), (block,))  # n_envs: padding
    src = jax.tree.map(lambda x: x[jnp.minimum(idx, n_envs - 1)], s)
    new, r = jax.vmap(lambda x: _fresh_for(env, x, i))(src)
    s = jax.tree.map(lambda a, b: a.at[idx].set(b, mode="drop"), s, new)
    roll = jax.tree.map(lambda a, b: a.at[idx].set(b, mode="drop"), roll, r)
    return j + 1, s, roll

  _, s, roll = jax.lax.while_loop(lambda c: c[0] * block < count, body, (jnp.int32(0), s, roll0))
  return s, roll


def end_record(s: EnvState, tables: RolloutTables) -> RolloutTables:
  """One env: if its rollout ended, its outcome, end time and distance walked go into the
  rollout tables (the next rollout starts at this replan)."""
  ended = ~s.alive
  now = (s.outcome, s.time, s.walked)
  return RolloutTables(
      *[t.at[s.rid].set(jnp.where(ended, v, t[s.rid])) for t, v in zip(tables, now)]
  )


def finish_env(s: EnvState, tables: RolloutTables, edges, samples, rolls, started, roll0):
  """One env after the chunk: its rollout table (index r holds rollout r's terrain, rollout 0
  from the chunk start; the last rollout RUNNING if cut by the chunk's end) and its records."""
  outcomes = tables.outcome.at[s.rid].set(s.outcome)
  end_t = tables.end_time.at[s.rid].set(s.time)
  walked = tables.walked.at[s.rid].set(s.walked)
  samples = jax.tree.map(
      lambda x: x.reshape((x.shape[0] * x.shape[1] * x.shape[2],) + x.shape[3:]), samples
  )
  rid_started = jnp.cumsum(started.astype(jnp.int32))  # rollout id started at each replan
  slot = jnp.where(started, rid_started, outcomes.shape[0])

  def table(values, first, like):
    return like.at[slot].set(values, mode="drop").at[0].set(first)

  comp = table(rolls.component, roll0.component, jnp.zeros_like(outcomes))
  diff = table(rolls.difficulty, roll0.difficulty, jnp.zeros(outcomes.shape, jnp.float32))
  goal = table(rolls.goal_xy, roll0.goal_xy, jnp.zeros(outcomes.shape + (2,)))
  return edges, samples, RolloutRecord(outcomes, comp, diff, goal, end_t, walked), s


def run_chunk(env: RolloutEnv, key, block: int = 0, shard=None):
  """One chunk of every env (the jitted unit of collection): ``(edges, samples, rollouts,
  final state)``, each with a leading env axis. ``block`` > 0: ended-env resets in blocks;
  ``shard``: a sharding of the env axis (envs are independent, so each device runs its own)."""
  cfg = env.cfg
  keys = jax.random.split(key, cfg.num_envs)
  if shard is not None:
    keys = jax.lax.with_sharding_constraint(keys, shard)
  s, roll0 = jax.vmap(env.reset, (0, None))(keys, 0)
  n_r = cfg.replans_per_chunk + 1
  tables = RolloutTables(
      jnp.zeros((cfg.num_envs, n_r), jnp.int32),
      jnp.zeros((cfg.num_envs, n_r), jnp.float32),
      jnp.zeros((cfg.num_envs, n_r), jnp.float32),
  )

  def step(carry, i):  # all envs: the resets at the batch level, the rest per env
    s, tables = carry
    started = ~s.alive
    tables = jax.vmap(end_record)(s, tables)
    s, roll_new = reset_ended_envs(env, s, i, block) if block else reset_every_env(env, s, i)
    s, (edges, samples) = replan_period(env, s)
    return (s, tables), (edges, samples, roll_new, started)

  (s, tables), (edges, samples, rolls, started) = jax.lax.scan(
      step, (s, tables), jnp.arange(1, cfg.replans_per_chunk + 1)
  )
  env_major = lambda t: jax.tree.map(
      lambda x: jnp.swapaxes(x, 0, 1), t
  )  # (replans, envs) -> (envs, replans)
  return jax.vmap(finish_env)(
      s, tables, env_major(edges), env_major(samples), env_major(rolls), env_major(started), roll0
  )


def label_env(
    e_cfg: perception_edges.EdgeConfig, edges: EdgeRecord, samples: Sample, rolls: RolloutRecord
) -> EdgeLabels:
  """One env's edges labelled from its samples: the mean sample cost in each edge's corridor
  after its plan time within its rollout (the paper's label), the blame label
  (``rollout.blame``), energy and tracking, and whether the edge is kept (its rollout ended
  inside the chunk with a finite state, enough samples)."""
  flat = jax.tree.map(lambda x: x.reshape((-1,) + x.shape[2:]), edges)

  def one(a, b, t_plan, rid):
    ok = samples.valid & (samples.rid == rid)
    return (
        perception_edges.edge_traversal_cost(
            samples.xy, samples.cost, samples.time, ok, a, b, t_plan, e_cfg
        ),
        perception_edges.edge_effort(
            samples.xy, samples.energy, samples.tracking, samples.time, ok, a, b, t_plan, e_cfg
        ),
    )

  c, eff = jax.vmap(one)(flat.a, flat.b, flat.t_plan, flat.rid)
  out = rolls.outcome[flat.rid]
  keep = flat.valid & c.keep & (out != RUNNING) & (out != NONFINITE)
  blame, blame_w = rollout_blame.blame_labels(edges, samples, rolls)
  return EdgeLabels(
      keep=keep,
      label=c.label,
      cost=c.cost,
      n_samples=c.n_samples,
      outcome=out,
      blame=blame.reshape(-1),
      blame_weight=blame_w.reshape(-1),
      energy=eff.energy_per_m,
      tracking=eff.tracking,
      component=rolls.component[flat.rid],
      difficulty=rolls.difficulty[flat.rid],
  )


def label_chunk(
    e_cfg: perception_edges.EdgeConfig, edges: EdgeRecord, samples: Sample, rolls: RolloutRecord
) -> EdgeLabels:
  """:func:`label_env` of every env of a chunk (mapped in batches of at most 64 envs)."""
  n_envs = rolls.outcome.shape[0]
  return jax.lax.map(
      lambda x: label_env(e_cfg, *x), (edges, samples, rolls), batch_size=min(n_envs, 64)
  )
