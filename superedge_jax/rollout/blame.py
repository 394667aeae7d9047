"""Labels that blame the right edge: each failure counts once, for the edge it happened on.

In: one env's chunk records (``EdgeRecord`` (replans, K), ``Sample`` (S,), ``RolloutRecord``).
Out: per edge record, ``blame`` (1: the failure of its rollout is blamed on this edge, 0: not)
and ``blame_weight`` (1 / the number of the rollout's records of the blamed edge for those,
1 for the others), so that each failure event counts once in training.

The paper's corridor labels (``edges.edge_traversal_cost``) call an edge failed when a
failure sample lies in its corridor at any time after its plan: one failure makes positives
of every edge whose corridor holds that point (adjacent edges share their corridors' end
caps; an edge walked past long before and returned to counts as well), and of every plan's
record of them (replans every second repeat the same edges). Here a failed rollout's failure
is blamed on one edge: of the rollout's last plan before the failure, the look-ahead edge the
robot was on when it fell (the one nearest the failure point), or, for a robot that got
stuck, the edge it was trying to enter (the one holding the point ``stuck_ahead`` metres
further along that plan's path, since the stuck rule fires in front of the obstacle). Every
record of that edge from the rollout's plans before the failure is a positive (the plans that
led the robot there, seen from near and far), each weighted 1 / their number; every other
record is a negative.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from superedge_jax.data.batch import STUCK
from superedge_jax.rollout.env import EdgeRecord, RolloutRecord, Sample

STUCK_AHEAD_M = 0.5  # about one body length of the ANYmal C


def failure_events(samples: Sample, n_slots: int):
  """Per rollout slot: (failed, time, xy) of its failure sample (the one sample of a rollout
  that carries a failure cost; a rollout has at most one)."""
  fail = samples.valid & (samples.cost > 0)
  seg = jnp.where(fail, samples.rid, n_slots)
  t = jax.ops.segment_max(jnp.where(fail, samples.time, -jnp.inf), seg, num_segments=n_slots + 1)[
      :-1
  ]
  cnt = jax.ops.segment_sum(fail.astype(jnp.float32), seg, num_segments=n_slots + 1)[:-1]
  xy = jax.ops.segment_sum(
      jnp.where(fail[:, None], samples.xy, 0.0), seg, num_segments=n_slots + 1
  )[:-1]
  return cnt > 0, t, xy / jnp.maximum(cnt, 1.0)[:, None]


def path_projection(a, b, valid, p):
  """``(u, dist)`` per segment ``a[k] -> b[k]`` of one plan's path: the fraction along it of
  the point nearest ``p``, and that point's distance from ``p`` (inf for invalid segments)."""
  ab = b - a
  u = jnp.clip(jnp.sum((p - a) * ab, -1) / jnp.maximum(jnp.sum(ab * ab, -1), 1e-12), 0.0, 1.0)
  return u, jnp.where(valid, jnp.linalg.norm(a + u[:, None] * ab - p, axis=-1), jnp.inf)


def blamed_index(a, b, valid, p, ahead):
  """The look-ahead index of one plan's path (segments ``a[k] -> b[k]``, ``valid[k]``) that
  holds the point ``ahead`` metres along the path past the projection of ``p`` on it."""
  lens = jnp.where(valid, jnp.linalg.norm(b - a, axis=-1), 0.0)
  s0 = jnp.cumsum(lens) - lens
  u, dist = path_projection(a, b, valid, p)
  k = jnp.argmin(dist)
  target = s0[k] + u[k] * lens[k] + ahead
  n_valid = jnp.sum(valid)
  return jnp.clip(jnp.sum(valid & (s0 <= target)) - 1, 0, jnp.maximum(n_valid - 1, 0))


def blame_labels(
    edges: EdgeRecord, samples: Sample, rolls: RolloutRecord, stuck_ahead: float = STUCK_AHEAD_M
):
  """``(blame, blame_weight)``, each (replans, K): see the module doc."""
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
  blamed = (
      before[:, None]
      & edges.valid
      & (edges.edge_id == rollout_eid[rid][:, None])
      & (rollout_eid[rid][:, None] >= 0)
  )
  per_rollout = jax.ops.segment_sum(
      jnp.sum(blamed, axis=1).astype(jnp.float32), rid, num_segments=n_slots
  )
  weight = jnp.where(blamed, 1.0 / jnp.maximum(per_rollout[rid][:, None], 1.0), 1.0)
  return blamed.astype(jnp.int32), weight
