"""The edge examples' types: ``EdgeBatch`` (the arrays a classifier reads), ``EdgeLabels``
(what the rollouts say of each planned edge) and ``Example`` (one dataset chunk's fields per
kept edge, with their dtypes in :data:`EXAMPLE_DTYPES`): the one schema that the collection
loop, the labels, the chunk writer and the loaders share."""

from __future__ import annotations

from typing import Mapping, NamedTuple

import jax
import numpy as np

# the rollout outcome codes of the ``outcome`` field (how an example's rollout ended)
# no_route: the planner found no acceptable route and the robot stopped (navigation with
# ``collect.end_without_route``; never in a collection with the default settings)
RUNNING, GOAL, FELL, STUCK, TIMEOUT, NONFINITE, NO_ROUTE = 0, 1, 2, 3, 4, 5, 6
OUTCOMES = ("running", "goal", "fell", "stuck", "timeout", "nonfinite", "no_route")


class EdgeBatch(NamedTuple):
  """A batch of edge examples: height fields, point counts, labels, costs, look-ahead and distance."""

  # (N, G, G) float: cell mean height relative to the reference, m (empty cells: fill)
  heights: jax.Array
  counts: jax.Array  # (N, G, G) float: points per cell
  label: jax.Array  # (N,) float 0/1: 1 = untraversable
  cost: jax.Array  # (N,) float: raw traversal cost
  lookahead: jax.Array  # (N,) int32: index of the edge in its plan (0 = current)
  distance: jax.Array  # (N,) float: robot-to-edge distance at plan time, m


class EdgeLabels(NamedTuple):
  """Each planned edge's labels (``rollout.loop.label_env``; one entry per planned edge)."""

  keep: jax.Array  # bool: the edge is an example (rollout ended in the chunk, finite, samples)
  label: jax.Array  # 0/1: the rollout failed in the edge's corridor after its plan time
  cost: jax.Array  # the mean sample cost in the corridor after the plan time
  n_samples: jax.Array  # samples in the corridor
  outcome: jax.Array  # the edge's rollout outcome code (``OUTCOMES``)
  blame: jax.Array  # 0/1: the rollout's failure is blamed on this edge (``rollout.blame``)
  blame_weight: jax.Array  # the blame label's weight (each failure counts once)
  energy: jax.Array  # actuators' energy in the corridor per metre of edge, J/m
  tracking: jax.Array  # mean speed-tracking error in the corridor, m/s
  component: jax.Array  # the rollout terrain's component index
  difficulty: jax.Array  # the rollout terrain's difficulty


class Example(NamedTuple):
  """One dataset chunk's fields, one row per kept edge: the ``EdgeBatch`` fields first."""

  heights: np.ndarray  # (N, G, G) observed cell heights, relative to the reference
  counts: np.ndarray  # (N, G, G) points per cell
  label: np.ndarray  # (N,) the corridor failure label
  cost: np.ndarray  # (N,) the corridor cost
  lookahead: np.ndarray  # (N,) index of the edge in its plan
  distance: np.ndarray  # (N,) robot-to-edge distance at plan time, m
  heights_true: np.ndarray  # (N, G, G) the terrain's own heights over the same cells
  energy: np.ndarray  # (N,) J/m in the corridor
  tracking: np.ndarray  # (N,) m/s speed-tracking error in the corridor
  n_points: np.ndarray  # (N,) memory points in the edge's region
  n_samples: np.ndarray  # (N,) samples in the corridor
  family: np.ndarray  # (N,) the terrain family's name
  component: np.ndarray  # (N,) the terrain component's index
  difficulty: np.ndarray  # (N,) the terrain's difficulty
  rollout: np.ndarray  # (N,) the rollout's id, unique over the dataset's chunks
  edge_a: np.ndarray  # (N, 2) the edge's start, world frame
  edge_b: np.ndarray  # (N, 2) the edge's end
  edge_id: np.ndarray  # (N,) the edge's index in the graph
  t_plan: np.ndarray  # (N,) plan time, s
  outcome: np.ndarray  # (N,) the rollout outcome code
  blame: np.ndarray  # (N,) the blame label
  blame_weight: np.ndarray  # (N,) its weight


# each Example field's dtype on disk (the chunk writer casts to it, once)
EXAMPLE_DTYPES = {
    "heights": np.float32,
    "counts": np.float32,
    "label": np.float32,
    "cost": np.float32,
    "lookahead": np.int32,
    "distance": np.float32,
    "heights_true": np.float32,
    "energy": np.float32,
    "tracking": np.float32,
    "n_points": np.int32,
    "n_samples": np.int32,
    "family": np.str_,
    "component": np.int32,
    "difficulty": np.float32,
    "rollout": np.int64,
    "edge_a": np.float32,
    "edge_b": np.float32,
    "edge_id": np.int32,
    "t_plan": np.float32,
    "outcome": np.int32,
    "blame": np.int8,
    "blame_weight": np.float32,
}
assert tuple(EXAMPLE_DTYPES) == Example._fields and Example._fields[:6] == EdgeBatch._fields


def as_example(fields: Mapping) -> Example:
  """An :class:`Example` of ``fields`` (every field by name), each cast to its dtype; one
  ValueError naming a missing or unknown field."""
  missing = [k for k in Example._fields if k not in fields]
  extra = sorted(set(fields) - set(Example._fields))
  if missing or extra:
    raise ValueError(f"example fields: missing {missing}, unknown {extra}")
  return Example(*[np.asarray(fields[k]).astype(EXAMPLE_DTYPES[k]) for k in Example._fields])


def edge_batch(ex) -> EdgeBatch:
  """The :class:`EdgeBatch` part of an Example (or of any record with those fields)."""
  return EdgeBatch(*[getattr(ex, k) for k in EdgeBatch._fields])


def unlabelled_batch(heights, counts, distance, lookahead=None) -> EdgeBatch:
  """An :class:`EdgeBatch` of edges to score (no label or cost: zeros; look-ahead 0 unless
  given), as the planner and the bound hand edges to a classifier."""
  import jax.numpy as jnp

  n = jnp.shape(heights)[0]
  z = jnp.zeros((n,), jnp.float32)
  la = jnp.zeros((n,), jnp.int32) if lookahead is None else jnp.asarray(lookahead, jnp.int32)
  return EdgeBatch(
      jnp.asarray(heights, jnp.float32),
      jnp.asarray(counts, jnp.float32),
      z,
      z,
      la,
      jnp.asarray(distance, jnp.float32),
  )
