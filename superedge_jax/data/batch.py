"""The core type of the edge examples: ``EdgeBatch``, the arrays a classifier reads and a
dataset chunk holds (the collected datasets add more fields beside it, see ``dataset``)."""

from __future__ import annotations

from typing import NamedTuple

import jax


class EdgeBatch(NamedTuple):
  """A batch of edge examples: height fields, point counts, labels, costs, look-ahead and distance."""

  heights: (
      jax.Array
  )  # (N, G, G) float: cell mean height relative to the reference, m (empty cells: fill)
  counts: jax.Array  # (N, G, G) float: points per cell
  label: jax.Array  # (N,) float 0/1: 1 = untraversable
  cost: jax.Array  # (N,) float: raw traversal cost
  lookahead: jax.Array  # (N,) int32: index of the edge in its plan (0 = current)
  distance: jax.Array  # (N,) float: robot-to-edge distance at plan time, m
