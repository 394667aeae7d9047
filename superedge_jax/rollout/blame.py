"""Labels that blame the right edge: each failure counts once, for the edge it happened on.

In: one env's chunk records (``EdgeRecord`` (replans, K), ``Sample`` (S,), ``RolloutRecord``).
Out: per edge record, ``blame`` 1 (the failure of its rollout is blamed on it), 0 (not), or
-1 (left out: an earlier plan's record of the blamed edge).

The paper's corridor labels (``edges.edge_traversal_cost``) call an edge failed when a
failure sample lies in its corridor at any time after its plan: one failure makes a positive
of every plan's record of every edge whose corridor holds that point (replans every second
repeat the same edges, adjacent edges share their corridors' end caps), however long ago the
plan was. Here a failed rollout's failure is blamed on one edge of the plan that led there
(the rollout's last plan before the failure): the look-ahead edge the robot was on when it
fell (the one nearest the failure point), or, for a robot that got stuck, the edge it was
trying to enter (the one holding the point ``stuck_ahead`` metres further along that plan's
path from the robot, since the stuck rule fires in front of the obstacle). That record is the
one positive of the failure. The records of the same edge from earlier plans of the rollout
are left out (-1: neither positive nor negative), so the failure counts once; every other
record is a negative.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp

from superedge_jax.data.dataset import STUCK
from superedge_jax.rollout.env import EdgeRecord, RolloutRecord, Sample

STUCK_AHEAD_M = 0.5  # about one body length of the ANYmal C


def failure_events(samples: Sample, n_slots: int):
  """Per rollout slot: (failed, time, xy) of its failure sample (the one sample of a rollout
  that carries a failure cost; a rollout has at most one)."""
  fail = samples.valid & (samples.cost > 0)
  seg = jnp.where(fail, samples.rid, n_slots)
  t = jax.ops.segment_max(jnp.where(fail, samples.time, -jnp.inf), seg, num_segments=n_slots + 1)[:-1]
  cnt = jax.ops.segment_sum(fail.astype(jnp.float32), seg, num_segments=n_slots + 1)[:-1]
  xy = jax.ops.segment_sum(jnp.where(fail[:, None], samples.xy, 0.0), seg, num_segments=n_slots + 1)[:-1]
  return cnt > 0, t, xy / jnp.maximum(cnt, 1.0)[:, None]


def blamed_index(a, b, valid, p, ahead):
  """The look-ahead index of one plan's path (segments ``a[k] -> b[k]``, ``valid[k]``) that
  holds the point ``ahead`` metres along the path past the projection of ``p`` on it."""
  ab = b - a
  lens = jnp.where(valid, jnp.linalg.norm(ab, axis=-1), 0.0)
  s0 = jnp.cumsum(lens) - lens
  u = jnp.clip(jnp.sum((p - a) * ab, -1) / jnp.maximum(jnp.sum(ab * ab, -1), 1e-12), 0.0, 1.0)
  dist = jnp.where(valid, jnp.linalg.norm(a + u[:, None] * ab - p, axis=-1), jnp.inf)
  k = jnp.argmin(dist)
  target = s0[k] + u[k] * lens[k] + ahead
  n_valid = jnp.sum(valid)
  return jnp.clip(jnp.sum(valid & (s0 <= target)) - 1, 0, jnp.maximum(n_valid - 1, 0))


def blame_labels(edges: EdgeRecord, samples: Sample, rolls: RolloutRecord,
                 stuck_ahead: float = STUCK_AHEAD_M) -> jax.Array:
  """(replans, K) int32: 1 blamed, 0 not, -1 left out (see the module doc)."""
  n_slots = rolls.outcome.shape[0]
  failed, t_fail, xy_fail = failure_events(samples, n_slots)
  rid = edges.rid[:, 0]
  t = edges.t_plan[:, 0]
  row_ok = jnp.any(edges.valid, axis=1)
  before = row_ok & failed[rid] & (t < t_fail[rid])
  last_t = jax.ops.segment_max(jnp.where(before, t, -jnp.inf), rid, num_segments=n_slots)
  is_last = before & (t == last_t[rid])
  ahead = jnp.where(rolls.outcome[rid] == STUCK, stuck_ahead, 0.0)
  k_blame = jax.vmap(blamed_index)(edges.a, edges.b, edges.valid, xy_fail[rid], ahead)
  eid_blame = jnp.take_along_axis(edges.edge_id, k_blame[:, None], axis=1)[:, 0]
  rollout_eid = jax.ops.segment_max(jnp.where(is_last, eid_blame, -1), rid, num_segments=n_slots)
  k = jnp.arange(edges.edge_id.shape[1])
  positive = is_last[:, None] & (k[None, :] == k_blame[:, None])
  same_edge = before[:, None] & (edges.edge_id == rollout_eid[rid][:, None]) & (rollout_eid[rid][:, None] >= 0)
  return jnp.where(positive, 1, jnp.where(same_edge, -1, 0)).astype(jnp.int32)
