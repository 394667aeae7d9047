"""The planning graph: Halton-sampled nodes over the terrain square, k-nearest-neighbour edges.

The graph is static data shared by every env (the terrain square is the same size for all
envs; only the edge costs differ). It is built once, outside ``jit``, with NumPy, and
stored as fixed-size arrays: ``edges[e] = (i, j)`` with ``i < j`` gives edge id ``e``, an
index into any per-edge array (costs, evaluations); ``nbr[i, :]`` / ``nbr_edge[i, :]``
list each node's neighbours and the edge ids to them, padded with -1.

Node 0 is the terrain centre (the start area, as in the paper); goal nodes are the nodes in
the outer border band (``goal_band`` metres from the edge of the square).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

_PRIMES = (2, 3, 5, 7, 11, 13)


def halton(n: int, dims: int = 2, skip: int = 1, scramble_seed=None) -> np.ndarray:
  """The first ``n`` points (after ``skip``) of the Halton sequence in [0, 1)^dims.

  ``scramble_seed``: if given, each dimension's digits are permuted (random digit scrambling,
  with a fixed permutation per base), which removes the correlation of higher bases.
  """
  out = np.zeros((n, dims))
  idx = np.arange(skip, skip + n)
  rng = np.random.default_rng(scramble_seed) if scramble_seed is not None else None
  for d in range(dims):
    b = _PRIMES[d]
    perm = np.arange(b) if rng is None else np.concatenate([[0], 1 + rng.permutation(b - 1)])
    f, i, x = 1.0, idx.copy(), np.zeros(n)
    while np.any(i > 0):
      f /= b
      x += f * perm[i % b]
      i //= b
    out[:, d] = x
  return out


@dataclasses.dataclass(frozen=True)
class GraphConfig:
  """A Halton planning graph's size, connectivity and start and goal areas."""

  num_nodes: int = 1000  # Halton nodes of the graph
  k: int = 8  # neighbours per node (the union of both directions is kept)
  margin: float = 0.5  # nodes stay this far inside the terrain square, m
  goal_band: float = 1.5  # goal nodes lie within this distance of the square's border, m
  start_radius: float = 1.0  # nodes within this radius of the centre form the start area
  scramble_seed: int = -1  # < 0: plain Halton

  def validate(self):
    if self.num_nodes < 3:
      raise ValueError(f"graph num_nodes must be >= 3, got {self.num_nodes}")
    if not 1 <= self.k < self.num_nodes:
      raise ValueError(f"graph k must be in [1, num_nodes), got k={self.k}")
    if self.margin < 0 or self.goal_band <= 0 or self.start_radius < 0:
      raise ValueError(
          f"graph margin >= 0, goal_band > 0, start_radius >= 0 required; got "
          f"{self.margin}, {self.goal_band}, {self.start_radius}"
      )
    return self


@struct.dataclass
class Graph:
  """A k-nearest-neighbour Halton graph over the terrain square, with padded adjacency tables."""

  nodes: jax.Array  # (N, 2) world xy
  edges: jax.Array  # (E, 2) int32 node pairs, i < j
  edge_length: jax.Array  # (E,) Euclidean lengths
  nbr: jax.Array  # (N, D) int32 neighbour node ids, -1 padded
  nbr_edge: jax.Array  # (N, D) int32 edge ids, -1 padded
  goal_nodes: jax.Array  # (G,) int32 nodes in the border band
  start_nodes: jax.Array  # (S,) int32 nodes in the start area (node 0 first)

  @property
  def num_nodes(self):
    return self.nodes.shape[0]

  @property
  def num_edges(self):
    return self.edges.shape[0]


def build_graph(half_extent, cfg: GraphConfig = GraphConfig()) -> Graph:
  cfg.validate()
  sx, sy = (half_extent, half_extent) if np.isscalar(half_extent) else half_extent
  if min(sx, sy) <= cfg.margin:
    raise ValueError(f"graph margin={cfg.margin} leaves no room in half extents {(sx, sy)}")
  seed = None if cfg.scramble_seed < 0 else cfg.scramble_seed
  u = halton(cfg.num_nodes - 1, 2, scramble_seed=seed)
  lo = np.array([-sx + cfg.margin, -sy + cfg.margin])
  hi = -lo
  nodes = np.concatenate([[[0.0, 0.0]], lo + u * (hi - lo)], axis=0)
  d = np.linalg.norm(nodes[:, None] - nodes[None], axis=-1)
  np.fill_diagonal(d, np.inf)
  knn = np.argsort(d, axis=1)[:, : cfg.k]
  pairs = {(min(i, j), max(i, j)) for i in range(len(nodes)) for j in knn[i]}
  edges = np.array(sorted(pairs), np.int32)
  length = np.linalg.norm(nodes[edges[:, 0]] - nodes[edges[:, 1]], axis=1)
  adj = [[] for _ in nodes]
  for e, (i, j) in enumerate(edges):
    adj[i].append((j, e))
    adj[j].append((i, e))
  deg = max(len(a) for a in adj)
  nbr = -np.ones((len(nodes), deg), np.int32)
  nbr_edge = -np.ones((len(nodes), deg), np.int32)
  for i, a in enumerate(adj):
    for s, (j, e) in enumerate(a):
      nbr[i, s], nbr_edge[i, s] = j, e
  border = np.minimum(sx - np.abs(nodes[:, 0]), sy - np.abs(nodes[:, 1]))
  goal = np.nonzero(border <= cfg.goal_band)[0].astype(np.int32)
  start = np.nonzero(np.linalg.norm(nodes, axis=1) <= cfg.start_radius)[0].astype(np.int32)
  if len(goal) == 0:
    raise ValueError(f"no graph node lies within goal_band={cfg.goal_band} m of the border")
  return Graph(
      jnp.asarray(nodes, jnp.float32),
      jnp.asarray(edges),
      jnp.asarray(length, jnp.float32),
      jnp.asarray(nbr),
      jnp.asarray(nbr_edge),
      jnp.asarray(goal),
      jnp.asarray(start),
  )


def nearest_node(graph: Graph, xy) -> jax.Array:
  """Index of the node nearest to world ``xy`` (2,). Jittable; vmap over envs."""
  return jnp.argmin(jnp.sum((graph.nodes - jnp.asarray(xy)[None]) ** 2, axis=-1)).astype(jnp.int32)


def sample_goal(key, graph: Graph) -> jax.Array:
  """A goal node drawn uniformly from the border band."""
  return graph.goal_nodes[jax.random.randint(key, (), 0, graph.goal_nodes.shape[0])]
