"""Replays of a plan on the dataset's own terms: from one plan-time state, the rest of the
rollout run several times as the collection runs it, each labelled by the dataset's rules.

In: a :class:`superedge_jax.rollout.env.RolloutEnv`, its envs' states (batched) at the start
of a replan period, a key and a :class:`ReplayConfig`. Out (:func:`replay_round`): the plan's
:class:`EdgeRecord` (envs, K) and, per look-ahead edge and replay, its labels (envs, K, M).

Every env scans and plans once; that plan-time state (pose, joints, point memory, path, clock,
stuck clock) is copied ``replays`` times, and each copy walks on through the collection's own
loop (``rollout.loop``: the rest of this replan period, then whole replan periods with their
scans, replans and samples) until its rollout ends, under the collection's rollout timeout
and stuck rule and with its physics (the collection randomises neither friction nor mass, so
neither does a replay). The copies differ only in their keys (the policy's observation noise,
the sensors' noise after the plan); copy 0 keeps the env's own key, so it is the very run the
collection would have made from that state. Each copy's first plan is labelled by
``loop.label_env``, the collection's labeller: the corridor label, the blame label and the
``keep`` filter (enough samples in the corridor, a rollout that ended with a finite state).
``classifier.bound`` turns the labels into the label-noise bound.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from superedge_jax.planning import risk
from superedge_jax.rollout import loop
from superedge_jax.rollout.env import EdgeRecord, EnvState, RolloutEnv, RolloutRecord


@dataclasses.dataclass(frozen=True)
class ReplayConfig:
  """How many replays of each plan, and how many replan periods each runs."""

  replays: int = 8  # M
  periods: int = 0  # replan periods after the plan's; 0: enough to reach the rollout timeout

  def validate(self):
    if int(self.replays) < 2:
      raise ValueError(
          f"replay.replays must be >= 2 (the leave-one-out bound needs two), got {self.replays}"
      )
    if int(self.periods) < 0:
      raise ValueError(
          f"replay.periods must be >= 0 (0: until the rollout timeout), got {self.periods}"
      )
    return self


def periods_to_timeout(env: RolloutEnv, warmup: int) -> int:
  """Replan periods (the plan's included) a rollout planned after ``warmup`` whole periods
  needs to reach the collection's rollout timeout."""
  per = env.cfg.control_per_replan * env.ctrl_dt
  return max(1, -int(-round(env.cfg.rollout_timeout_s / per, 6) // 1) - int(warmup))


def _light(rec: EdgeRecord) -> EdgeRecord:
  """The record with 1x1 height fields (the labeller reads the geometry only)."""
  empty = lambda x: jnp.zeros(x.shape[:-2] + (1, 1), x.dtype)
  return rec._replace(
      heights=empty(rec.heights), counts=empty(rec.counts), heights_true=empty(rec.heights_true)
  )


def replay_keys(s: EnvState, key, replays: int):
  """(M, envs) keys: replay 0 the envs' own (the collection's run), the others drawn from ``key``."""
  drawn = jax.vmap(lambda m: jax.random.split(jax.random.fold_in(key, m), s.key.shape[0]))(
      jnp.arange(1, replays)
  )
  return jnp.concatenate([s.key[None], drawn], axis=0)


def replay_round(env: RolloutEnv, s: EnvState, key, cfg: ReplayConfig, periods: int, warmup=0):
  """Every env (batched, at the start of a replan period) walks ``warmup`` replan periods
  (traced: one program for every warm-up), plans, and its plan is replayed ``cfg.replays``
  times for ``periods`` replan periods in all (the plan's included): ``(rec (envs, K),
  labels)`` with ``labels`` a dict of (envs, K, M) arrays: ``corridor`` (the paper's label),
  ``blame``, ``kept`` (the dataset's filter) and ``n_samples``, each as ``loop.label_env``
  gives them for the plan's edges.

  One loop of the collection's replan period (``loop.replan_period``) runs the warm-up and
  the replays, so the program holds the lidar, the planner and the control steps once: the
  ``replays`` copies of each env walk the warm-up together, and right after the plan every
  copy takes copy 0's state (so every replay starts from the very plan-time state of the
  collection's run, whatever the device's arithmetic) and its replay's key."""
  m, n = int(cfg.replays), s.alive.shape[0]
  tile = lambda x: jnp.broadcast_to(x[None], (m,) + x.shape).reshape((m * n,) + x.shape[1:])
  first_copy = lambda t: jax.tree.map(lambda x: x[:n], t)
  warmup = jnp.asarray(warmup, jnp.int32)

  def synced(args):  # right after the plan: copy 0's state and plan for every replay
    s, rec = jax.tree.map(first_copy, args)
    s, rec = s.replace(rid=jnp.zeros_like(s.rid)), rec._replace(rid=jnp.zeros_like(rec.rid))
    copies = jax.tree.map(tile, s).replace(
        key=replay_keys(s, key, m).reshape((m * n,) + s.key.shape[1:])
    )
    return copies, jax.tree.map(tile, rec)

  def period(i, s):  # the collection's replan period; at period ``warmup`` the plan is shared
    after_plan = lambda *a: jax.lax.cond(i == warmup, synced, lambda x: x, a)
    return loop.replan_period(env, s, after_plan=after_plan)

  # one period's records, shaped as replan_period gives them (envs first, samples (envs,
  # n_lidar, n_sample, ...)), from the plan and one sample alone: tracing a whole period
  # for its shapes would trace the control steps twice
  copies = jax.tree.map(tile, s)
  plan = jax.eval_shape(lambda x: risk.plan_envs(env.plan, (x,), env.cfg.plan_batch)[1], copies)
  smp = jax.eval_shape(lambda x: jax.vmap(env.sample)(x, x.alive)[1], copies)
  lidar_periods = (env.n_lidar, env.n_sample)
  smp = jax.tree.map(
      lambda x: jax.ShapeDtypeStruct(x.shape[:1] + lidar_periods + x.shape[1:], x.dtype), smp
  )
  edges0, samples0 = jax.tree.map(lambda x: jnp.zeros((periods,) + x.shape, x.dtype), (plan, smp))
  rec0 = jax.tree.map(lambda x: jnp.zeros((n,) + x.shape[1:], x.dtype), plan)

  def body(i, c):
    s, rec, edges, samples = c
    s, (e, smp) = period(i, s)
    rec = jax.tree.map(lambda a, b: jnp.where(i == warmup, a, b), first_copy(e), rec)
    j = jnp.maximum(i - warmup, 0)  # replay period j; the warm-up's periods are not kept
    put = lambda buf, x: buf.at[j].set(jnp.where(i >= warmup, x, buf[j]))
    return s, rec, jax.tree.map(put, edges, _light(e)), jax.tree.map(put, samples, smp)

  init = (copies, rec0, _light(edges0), samples0)
  s, rec, edges, samples = jax.lax.fori_loop(0, warmup + periods, body, init)
  env_major = lambda t: jax.tree.map(lambda x: jnp.swapaxes(x, 0, 1), t)
  edges, samples = env_major(edges), env_major(samples)  # (M * N, periods, ...)
  samples = jax.tree.map(
      lambda x: x.reshape((x.shape[0], x.shape[1] * x.shape[2] * x.shape[3]) + x.shape[4:]), samples
  )
  one = lambda x: x[:, None]
  rolls = RolloutRecord(
      one(s.outcome),
      one(jnp.zeros_like(s.outcome)),
      one(jnp.zeros_like(s.time)),
      one(env.graph.nodes[s.goal]),
      one(s.time),
      one(s.walked),
  )
  lab = loop.label_chunk(env.cfg.edges, edges, samples, rolls)
  k = rec.valid.shape[1]
  first = lambda x: jnp.moveaxis(x[:, :k].reshape(m, n, k), 0, -1)  # the plan's edges: period 0
  labels = {
      "corridor": first(lab.label).astype(jnp.uint8),
      "blame": first(lab.blame).astype(jnp.uint8),
      "kept": first(lab.keep),
      "n_samples": first(lab.n_samples),
  }
  return rec, labels
