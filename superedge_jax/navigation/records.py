"""What a navigation run keeps of each env chunk, and its summary (NumPy, host side).

A chunk record holds rollout 0 of every env (same terrain, start and goal for every
planner): its outcome, end time and walked length, the edges the planner judged, and where
the distribution is one tiled ``mixture`` (``nav_test``), the tile family it ended on.
"""
from __future__ import annotations

import jax
import numpy as np

from superedge_jax.rollout import collect as C
from superedge_jax.sim import terrain as T


def chunk_record(edges, rolls, end_tile=None) -> dict:
  """One env chunk's run as JSON-able lists (``end_tile``: see :func:`end_tiles`)."""
  valid = np.asarray(edges.valid)[..., 0] & (np.asarray(edges.rid)[..., 0] == 0)
  ev = np.asarray(edges.evaluations)[..., 0]
  rec = {"outcome": np.asarray(rolls.outcome)[:, 0].tolist(), "end_time": np.asarray(rolls.end_time)[:, 0].tolist(),
         "walked": np.asarray(rolls.walked)[:, 0].tolist(), "evaluations_sum": float(ev[valid].sum()),
         "evaluations_count": int(valid.sum())}
  if end_tile is not None:
    rec["end_tile"] = list(end_tile)
  return rec


def end_xy(samples) -> np.ndarray:
  """(envs, 2) base (x, y) at the last sample of every env's rollout 0 (where it fell, got
  stuck or reached its goal; where it is for a rollout still running)."""
  mask = np.asarray(samples.valid) & (np.asarray(samples.rid) == 0)
  if not mask.any(1).all():
    raise ValueError(f"rollout 0 has no sample in envs {np.flatnonzero(~mask.any(1)).tolist()}")
  last = mask.shape[1] - 1 - np.argmax(mask[:, ::-1], axis=1)
  return np.asarray(samples.xy)[np.arange(mask.shape[0]), last]


def end_tiles(dist, chunk_key, samples):
  """The family of the tile each env's rollout 0 ended on, for a distribution of one tiled
  ``mixture`` component (``nav_test``); None for any other distribution."""
  p = T.tiled_mixture(dist)
  if p is None:
    return None
  xy = end_xy(samples)
  keys = C.first_terrain_keys(chunk_key, xy.shape[0])
  grid = np.asarray(jax.vmap(lambda k: T.sample_tiles(k, dist))(keys))  # (envs, tiles, tiles)
  r, c = (np.asarray(v) for v in T.tile_of(xy, dist.size, grid.shape[1]))
  return np.asarray(p["families"])[grid[np.arange(xy.shape[0]), r, c]].tolist()


def outcomes_by_tile(outcome, tile) -> dict:
  """{tile kind: {outcome name: rollouts that ended so on a tile of that kind}}."""
  return {kind: {name: int(((outcome == code) & (tile == kind)).sum()) for code, name in enumerate(C.OUTCOMES)}
          for kind in dict.fromkeys(tile.tolist())}


def column(records, key, dtype=np.float64) -> np.ndarray:
  """One per-env field of several chunk records, concatenated in record order."""
  return np.concatenate([np.asarray(r[key], dtype) for r in records])


def summarize(records, graph_edges: int) -> dict:
  """Rates over all rollouts; time to goal and walked length over each planner's successes."""
  out, t, w = column(records, "outcome", np.int32), column(records, "end_time"), column(records, "walked")
  n_ev = sum(r["evaluations_count"] for r in records)
  goal = out == C.GOAL
  return {"rollouts": int(out.size), "ended": int((out != C.RUNNING).sum()), "success_rate": float(goal.mean()),
          "fall_rate": float((out == C.FELL).mean()), "stuck_rate": float((out == C.STUCK).mean()),
          "timeout_or_running_rate": float(((out == C.TIMEOUT) | (out == C.RUNNING)).mean()),
          "time_to_goal_s": float(t[goal].mean()) if goal.any() else None,
          "path_length_m": float(w[goal].mean()) if goal.any() else None,
          "evaluations_per_replan": sum(r["evaluations_sum"] for r in records) / n_ev if n_ev else 0.0,
          "graph_edges": int(graph_edges),
          **({"outcomes_by_end_tile": outcomes_by_tile(out, np.concatenate([r["end_tile"] for r in records]))}
             if all("end_tile" in r for r in records) else {})}


def paired_goal_stats(first, second) -> dict:
  """Time to goal and walked length of two planners over the rollouts that both finished
  (paired: the same env's rollout 0), each planner's mean and the mean of the differences."""
  oa, ob = column(first, "outcome", np.int32), column(second, "outcome", np.int32)
  if oa.size != ob.size:
    raise ValueError(f"paired_goal_stats: {oa.size} and {ob.size} rollouts are not paired")
  both = (oa == C.GOAL) & (ob == C.GOAL)
  res = {"both_reached_goal": int(both.sum())}
  for key, name in (("end_time", "time_to_goal_s"), ("walked", "path_length_m")):
    a, b = column(first, key)[both], column(second, key)[both]
    res[name] = {"first": float(a.mean()), "second": float(b.mean()), "difference": float((b - a).mean())} \
        if both.any() else None
  return res
