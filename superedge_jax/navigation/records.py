"""What a navigation run keeps of each env chunk, and its summary (NumPy, host side).

A chunk record holds rollout 0 of every env (same terrain, start and goal for every
planner): its outcome, end time and walked length, the edges the planner judged, and where
the distribution is one tiled ``mixture`` (``nav_test``), the tile family it ended on.
"""

from __future__ import annotations

import jax
import numpy as np

from superedge_jax.rollout import collect
from superedge_jax.rollout import env
from superedge_jax.sim import terrain


def _last_sample(samples):
  """``(mask, last)``: which samples (envs, S) belong to rollout 0, and per env the index of
  its last one (meaningless for an env without any: check ``mask.any(1)``)."""
  mask = np.asarray(samples.valid) & (np.asarray(samples.rid) == 0)
  return mask, mask.shape[1] - 1 - np.argmax(mask[:, ::-1], axis=1)


def route_stats(
    edges,
    samples,
    rolls,
    window_s: float = 20.0,
    min_points: int = 10,
    block_threshold: float = 0.5,
    rise: float = 0.1,
) -> dict:
  """Per env, of rollout 0: how its route changed and how it progressed, the measures of
  over-caution. ``route_changes``: replans whose first edge is neither the last plan's first
  nor its second (not progress along the route); ``turn_backs``: replans whose first edge points
  against the last plan's (cosine below ``rollout.env.TURN_BACK_COSINE``, -0.5);
  ``turn_backs_unobserved``: those whose new first
  edge holds fewer than ``min_points`` points (SuperEdge's default, below which an edge keeps its
  optimistic cost); ``first_unobserved``: the replans whose first edge does;
  ``goal_distance``: base-to-goal distance at the rollout's last sample; ``progress_last``:
  how much nearer the goal it came over its last ``window_s`` seconds (negative: farther).

  Each turn-back's cause, from the planner's records of the route it left (the last plan's
  first edge ahead of the robot, ``EdgeRecord.left_p`` / ``left_points``), in this order:
  ``turn_backs_lost_points``: that edge held at least ``min_points`` points at the last replan
  and fewer now (the memory forgot it); ``turn_backs_blocked``: its p now is above
  ``block_threshold``; ``turn_backs_riskier``: its p rose by more than ``rise`` since the last
  replan; ``turn_backs_elsewhere``: none of these (costs elsewhere changed: another route got
  cheaper). Records without the planner's fields (a planner that keeps no p) count every
  turn-back as elsewhere unless its points were lost."""
  eid, a, b = (
      np.asarray(edges.edge_id)[..., 0],
      np.asarray(edges.a)[..., 0, :],
      np.asarray(edges.b)[..., 0, :],
  )
  ok = np.asarray(edges.valid)[..., 0] & (np.asarray(edges.rid)[..., 0] == 0)
  second = np.asarray(edges.edge_id)[..., 1] if np.asarray(edges.edge_id).shape[-1] > 1 else eid
  d = b - a
  d = d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-9)
  both = ok[:, 1:] & ok[:, :-1]
  changed = both & (eid[:, 1:] != eid[:, :-1]) & (eid[:, 1:] != second[:, :-1])
  back = both & (np.sum(d[:, 1:] * d[:, :-1], -1) < env.TURN_BACK_COSINE)
  blind = np.asarray(edges.n_points)[..., 0] < min_points
  mask, last = _last_sample(samples)
  t, xy = np.asarray(samples.time), np.asarray(samples.xy)
  goal = np.asarray(rolls.goal_xy)[:, 0]
  dist = np.linalg.norm(xy - goal[:, None], axis=-1)
  rows = np.arange(mask.shape[0])
  first = np.argmax(mask & (t >= t[rows, last][:, None] - window_s), axis=1)
  has = mask.any(1)
  gd = np.where(has, dist[rows, last], np.nan)
  prog = np.where(has, dist[rows, first] - dist[rows, last], np.nan)
  as_list = lambda v: [None if not np.isfinite(x) else float(x) for x in v]
  causes = turn_back_causes(edges, back, min_points, block_threshold, rise)
  return {
      "route_changes": changed.sum(1).tolist(),
      "turn_backs": back.sum(1).tolist(),
      **{f"turn_backs_{k}": v.sum(1).tolist() for k, v in causes.items()},
      "turn_backs_unobserved": (back & blind[:, 1:]).sum(1).tolist(),
      "first_unobserved": (ok & blind).sum(1).tolist(),
      "goal_distance": as_list(gd),
      "progress_last": as_list(prog),
  }


CAUSES = ("lost_points", "blocked", "riskier", "elsewhere")


def turn_back_causes(edges, back, min_points, block_threshold, rise) -> dict:
  """{cause: (envs, replans - 1) bool}: each turn-back ``back`` of :func:`route_stats` under
  exactly one of :data:`CAUSES` (see there)."""
  pts = np.asarray(edges.n_points)[..., 0]
  nan = np.full(pts.shape, np.nan, np.float32)
  get = lambda k: nan if getattr(edges, k, None) is None else np.asarray(getattr(edges, k))[..., 0]
  left_p, left_pts, held = get("left_p"), get("left_points"), get("p_held")
  with np.errstate(invalid="ignore"):
    lost = (pts[:, :-1] >= min_points) & (left_pts[:, 1:] >= 0) & (left_pts[:, 1:] < min_points)
    blocked = left_p[:, 1:] > block_threshold
    riskier = left_p[:, 1:] > held[:, :-1] + rise
  out, left = {}, back.copy()
  for name, hit in zip(CAUSES[:3], (lost, blocked, riskier)):
    out[name] = left & hit
    left = left & ~hit
  out["elsewhere"] = left
  return out


def chunk_record(edges, rolls, end_tile=None, samples=None, goal_tile=None) -> dict:
  """One env chunk's run as JSON-able lists (``end_tile`` / ``goal_tile``: see
  :func:`end_tiles`, :func:`goal_tiles`; with ``samples``, the :func:`route_stats` too)."""
  valid = np.asarray(edges.valid)[..., 0] & (np.asarray(edges.rid)[..., 0] == 0)
  ev = np.asarray(edges.evaluations)[..., 0]
  rec = {
      "outcome": np.asarray(rolls.outcome)[:, 0].tolist(),
      "end_time": np.asarray(rolls.end_time)[:, 0].tolist(),
      "walked": np.asarray(rolls.walked)[:, 0].tolist(),
      "evaluations_sum": float(ev[valid].sum()),
      "evaluations_count": int(valid.sum()),
  }
  if end_tile is not None:
    rec["end_tile"] = list(end_tile)
  if goal_tile is not None:
    rec["goal_tile"] = list(goal_tile)
  if samples is not None:
    rec.update(route_stats(edges, samples, rolls))
  return rec


def tracks(samples, rolls, state, n: int, every: int = 5) -> dict:
  """The first ``n`` envs' rollout 0 for the paths figure: each one's base (x, y) at every
  ``every``-th sample, its outcome, goal, and the planner's per-edge belief at the chunk's end
  (NaN where it keeps none; the state's ``edge_belief``), as JSON-able lists."""
  mask, _ = _last_sample(samples)
  xy = np.asarray(samples.xy)
  belief = np.asarray(state.edge_belief)
  out = []
  for i in range(min(int(n), mask.shape[0])):
    pts = xy[i][mask[i]][::every]
    b = belief[i]
    out.append(
        {
            "env": i,
            "xy": np.round(pts, 3).tolist(),
            "outcome": int(np.asarray(rolls.outcome)[i, 0]),
            "goal": np.asarray(rolls.goal_xy)[i, 0].tolist(),
            "belief": [None if not np.isfinite(v) else round(float(v), 4) for v in b],
        }
    )
  return {"tracks": out}


def end_xy(samples) -> np.ndarray:
  """(envs, 2) base (x, y) at the last sample of every env's rollout 0 (where it fell, got
  stuck or reached its goal; where it is for a rollout still running)."""
  mask, last = _last_sample(samples)
  if not mask.any(1).all():
    raise ValueError(f"rollout 0 has no sample in envs {np.flatnonzero(~mask.any(1)).tolist()}")
  return np.asarray(samples.xy)[np.arange(mask.shape[0]), last]


def end_tiles(dist, chunk_key, samples):
  """The family of the tile each env's rollout 0 ended on, for a distribution of one tiled
  ``mixture`` component (``nav_test``); None for any other distribution."""
  return tiles_at(dist, chunk_key, end_xy(samples))


def goal_tiles(dist, chunk_key, rolls):
  """The family of the tile under each env's rollout 0's goal (as :func:`end_tiles`)."""
  return tiles_at(dist, chunk_key, np.asarray(rolls.goal_xy)[:, 0])


def tiles_at(dist, chunk_key, xy):
  """The family of the tile under (envs, 2) points ``xy``, one per env of the chunk of key
  ``chunk_key`` (its first rollouts' terrains), for a distribution of one tiled ``mixture``
  component; None for any other distribution."""
  p = terrain.tiled_mixture(dist)
  if p is None:
    return None
  xy = np.asarray(xy)
  keys = collect.first_terrain_keys(chunk_key, xy.shape[0])
  grid = np.asarray(jax.vmap(lambda k: terrain.sample_tiles(k, dist))(keys))  # (envs, tiles, tiles)
  r, c = (np.asarray(v) for v in terrain.tile_of(xy, dist.size, grid.shape[1]))
  return np.asarray(p["families"])[grid[np.arange(xy.shape[0]), r, c]].tolist()


def outcomes_by_tile(outcome, tile) -> dict:
  """{tile kind: {outcome name: rollouts that ended so on a tile of that kind}}."""
  return {
      kind: {
          name: int(((outcome == code) & (tile == kind)).sum())
          for code, name in enumerate(collect.OUTCOMES)
      }
      for kind in dict.fromkeys(tile.tolist())
  }


def column(records, key, dtype=np.float64) -> np.ndarray:
  """One per-env field of several chunk records, concatenated in record order."""
  return np.concatenate([np.asarray(r[key], dtype) for r in records])


def caution_summary(records, out) -> dict:
  """The :func:`route_stats` means over all rollouts, those that reached the goal, those still
  walking at the end (running or timed out), the stuck and the no-route ones; {} for records
  without them."""
  if not all("route_changes" in r for r in records):
    return {}
  groups = {
      "all": np.ones(out.shape, bool),
      "reached": out == collect.GOAL,
      "still_walking": (out == collect.RUNNING) | (out == collect.TIMEOUT),
      "stuck": out == collect.STUCK,
      "no_route": out == collect.NO_ROUTE,
  }
  res = {}
  for g, sel in groups.items():
    row = {"rollouts": int(sel.sum())}
    for key in (
        "route_changes",
        "turn_backs",
        *(f"turn_backs_{c}" for c in CAUSES),
        "turn_backs_unobserved",
        "first_unobserved",
        "goal_distance",
        "progress_last",
    ):
      if not all(key in r for r in records):  # records written before the key existed
        continue
      v = np.array(
          [np.nan if x is None else x for x in np.concatenate([r[key] for r in records])],
          np.float64,
      )[sel]
      row[key] = float(np.nanmean(v)) if np.isfinite(v).any() else None
    res[g] = row
  return {"route": res}


def summarize(records, graph_edges: int) -> dict:
  """Rates over all rollouts; time to goal and walked length over each planner's successes."""
  out, t, w = (
      column(records, "outcome", np.int32),
      column(records, "end_time"),
      column(records, "walked"),
  )
  n_ev = sum(r["evaluations_count"] for r in records)
  goal = out == collect.GOAL
  return {
      "rollouts": int(out.size),
      "ended": int((out != collect.RUNNING).sum()),
      "success_rate": float(goal.mean()),
      "fall_rate": float((out == collect.FELL).mean()),
      "stuck_rate": float((out == collect.STUCK).mean()),
      "no_route_rate": float((out == collect.NO_ROUTE).mean()),
      "timeout_or_running_rate": float(
          ((out == collect.TIMEOUT) | (out == collect.RUNNING)).mean()
      ),
      "time_to_goal_s": float(t[goal].mean()) if goal.any() else None,
      "path_length_m": float(w[goal].mean()) if goal.any() else None,
      "evaluations_per_replan": sum(r["evaluations_sum"] for r in records) / n_ev if n_ev else 0.0,
      "graph_edges": int(graph_edges),
      **caution_summary(records, out),
      **(
          {
              "outcomes_by_end_tile": outcomes_by_tile(
                  out, np.concatenate([r["end_tile"] for r in records])
              )
          }
          if all("end_tile" in r for r in records)
          else {}
      ),
      **(
          {
              "outcomes_by_goal_tile": outcomes_by_tile(
                  out, np.concatenate([r["goal_tile"] for r in records])
              )
          }
          if all("goal_tile" in r for r in records)
          else {}
      ),
  }


def paired_goal_stats(first, second) -> dict:
  """Time to goal and walked length of two planners over the rollouts that both finished
  (paired: the same env's rollout 0), each planner's mean and the mean of the differences."""
  oa, ob = column(first, "outcome", np.int32), column(second, "outcome", np.int32)
  if oa.size != ob.size:
    raise ValueError(f"paired_goal_stats: {oa.size} and {ob.size} rollouts are not paired")
  both = (oa == collect.GOAL) & (ob == collect.GOAL)
  res = {"both_reached_goal": int(both.sum())}
  for key, name in (("end_time", "time_to_goal_s"), ("walked", "path_length_m")):
    a, b = column(first, key)[both], column(second, key)[both]
    res[name] = (
        {"first": float(a.mean()), "second": float(b.mean()), "difference": float((b - a).mean())}
        if both.any()
        else None
    )
  return res
