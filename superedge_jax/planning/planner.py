"""Batched graph search in JAX: A* with a fixed iteration bound, a dense shortest-path sweep,
and a LazySP lazy evaluator.

Both are written for one env and vmap over envs (per-env start, goal and edge costs; the
graph is shared). Edge costs must be >= 0; ``inf`` marks a blocked edge. With
``heuristic_weight`` = 1 the Euclidean heuristic is admissible and consistent whenever
every edge costs at least its length (the naive and SuperEdge costs do); use 0 (Dijkstra)
for arbitrary non-negative costs.

:func:`sweep_plan` finds the same shortest path without a node-by-node loop: Bellman-Ford
relaxations of every node from all of its neighbours at once (a gather over the padded
neighbour table, no scatter), from the goal, until no distance changes; the path then follows
each node's best neighbour from the start. Its iterations are as many as the shortest paths'
hop counts (tens on the planning graph), each a few wide array operations, where A* runs one
loop iteration per expanded node; on an accelerator this is the faster search by far.
"""

from __future__ import annotations

from typing import Callable, NamedTuple, Optional

import jax
import jax.numpy as jnp

from superedge_jax.planning.graph import Graph

INF = jnp.inf


class Plan(NamedTuple):
  """A planned path: its nodes and edges (padded), cost, and search statistics."""

  nodes: jax.Array  # (L,) node path start..goal, -1 padded
  edges: jax.Array  # (L-1,) edge ids along the path, -1 padded
  cost: jax.Array  # () total cost (inf if not found)
  found: jax.Array  # () bool: a path exists and fits in L nodes
  num_nodes: jax.Array  # () int32 nodes on the path
  expanded: jax.Array  # () int32 nodes expanded


def astar(
    graph: Graph,
    start,
    goal,
    edge_cost,
    heuristic_weight: float = 1.0,
    max_path_len: int = 128,
    max_iters: Optional[int] = None,
) -> Plan:
  """Shortest path from ``start`` to ``goal`` under ``edge_cost`` (E,)."""
  n = graph.num_nodes
  max_iters = n if max_iters is None else max_iters
  start = jnp.asarray(start, jnp.int32)
  goal = jnp.asarray(goal, jnp.int32)
  h = heuristic_weight * jnp.linalg.norm(graph.nodes - graph.nodes[goal], axis=-1)
  g0 = jnp.full((n,), INF).at[start].set(0.0)
  open0 = jnp.zeros((n,), bool).at[start].set(True)
  state0 = (
      g0,
      open0,
      jnp.zeros((n,), bool),
      jnp.full((n,), -1, jnp.int32),
      jnp.bool_(False),
      jnp.int32(0),
  )

  def cond(s):
    g, op, closed, parent, done, it = s
    return ~done & (it < max_iters)

  def body(s):
    g, op, closed, parent, done, it = s
    f = jnp.where(op, g + h, INF)
    u = jnp.argmin(f)
    none_left = ~jnp.isfinite(f[u])
    reached = u == goal
    closed = closed.at[u].set(True)
    op = op.at[u].set(False)
    nb = graph.nbr[u]
    eid = graph.nbr_edge[u]
    valid = (nb >= 0) & ~none_left & ~reached
    nbs = jnp.where(valid, nb, 0)
    c = edge_cost[jnp.where(valid, eid, 0)]
    cand = g[u] + c
    better = valid & ~closed[nbs] & jnp.isfinite(cand) & (cand < g[nbs])
    tgt = jnp.where(better, nbs, n)  # n: out of range -> dropped
    g = g.at[tgt].set(cand, mode="drop")
    parent = parent.at[tgt].set(u.astype(jnp.int32), mode="drop")
    op = op.at[tgt].set(True, mode="drop")
    return g, op, closed, parent, none_left | reached, it + 1

  g, _, closed, parent, _, iters = jax.lax.while_loop(cond, body, state0)
  reachable = jnp.isfinite(g[goal]) & closed[goal]

  # Walk parents back from the goal, then reverse into a padded start..goal path.
  def back(node, _):
    nxt = jnp.where(node >= 0, parent[jnp.maximum(node, 0)], -1)
    nxt = jnp.where(node == start, -1, nxt)
    return nxt, node

  _, rev = jax.lax.scan(back, jnp.where(reachable, goal, -1), None, length=max_path_len)
  count = jnp.sum(rev >= 0).astype(jnp.int32)
  fits = rev[count - 1] == start
  found = reachable & fits
  idx = jnp.clip(count - 1 - jnp.arange(max_path_len), 0, max_path_len - 1)
  path = jnp.where((jnp.arange(max_path_len) < count) & found, rev[idx], -1)
  edges = path_edges(graph, path)
  return Plan(path, edges, jnp.where(found, g[goal], INF), found, jnp.where(found, count, 0), iters)


SEARCHES = ("astar", "sweep")


def goal_distances(graph: Graph, goal, edge_cost, max_iters: Optional[int] = None):
  """``(dist (N,), next_node (N,) int32, iterations)``: every node's shortest-path cost to
  ``goal`` under ``edge_cost`` (E,) (``inf`` where unreachable) and its next node on that path
  (-1 at the goal and where unreachable), by synchronous Bellman-Ford sweeps over the padded
  neighbour table. A node's next node changes only where its distance strictly improves, so the
  next-node links form a tree (no cycles, also with zero-cost edges). Costs must be >= 0."""
  n = graph.num_nodes
  max_iters = n if max_iters is None else int(max_iters)
  ok = graph.nbr >= 0
  nb = jnp.where(ok, graph.nbr, 0)
  c = jnp.where(ok, jnp.asarray(edge_cost, jnp.float32)[jnp.maximum(graph.nbr_edge, 0)], INF)
  goal = jnp.asarray(goal, jnp.int32)
  d0 = jnp.full((n,), INF, jnp.float32).at[goal].set(0.0)
  nxt0 = jnp.full((n,), -1, jnp.int32)

  def cond(s):
    return s[2] & (s[3] < max_iters)

  def body(s):
    d, nxt, _, it = s
    via = c + d[nb]  # (N, D) cost to the goal through each neighbour
    k = jnp.argmin(via, axis=1)
    best = jnp.take_along_axis(via, k[:, None], axis=1)[:, 0]
    better = best < d
    return (
        jnp.where(better, best, d),
        jnp.where(better, nb[jnp.arange(n), k], nxt),
        jnp.any(better),
        it + 1,
    )

  d, nxt, _, it = jax.lax.while_loop(cond, body, (d0, nxt0, jnp.bool_(True), jnp.int32(0)))
  return d, nxt, it


def sweep_plan(
    graph: Graph, start, goal, edge_cost, max_path_len: int = 128, max_iters: Optional[int] = None
) -> Plan:
  """The shortest path from ``start`` to ``goal`` under ``edge_cost`` (E,), as :func:`astar`
  gives it (the same path wherever the shortest one is unique), by :func:`goal_distances`;
  ``expanded`` holds the sweeps it took."""
  d, nxt, it = goal_distances(graph, goal, edge_cost, max_iters)
  start = jnp.asarray(start, jnp.int32)

  def step(node, _):
    return jnp.where(node >= 0, nxt[jnp.maximum(node, 0)], -1), node

  _, path = jax.lax.scan(step, start, None, length=max_path_len)
  count = jnp.sum(path >= 0).astype(jnp.int32)
  found = jnp.isfinite(d[start]) & (path[count - 1] == goal)
  path = jnp.where(found, path, -1)
  edges = path_edges(graph, path)
  return Plan(path, edges, jnp.where(found, d[start], INF), found, jnp.where(found, count, 0), it)


def path_edges(graph: Graph, path) -> jax.Array:
  """Edge ids between consecutive nodes of a padded path (-1 where either is padding)."""
  a, b = path[:-1], path[1:]
  ok = (a >= 0) & (b >= 0)
  nb = graph.nbr[jnp.maximum(a, 0)]
  match = nb == jnp.maximum(b, 0)[:, None]
  eid = jnp.sum(jnp.where(match, graph.nbr_edge[jnp.maximum(a, 0)], 0), axis=1)
  return jnp.where(ok & jnp.any(match, axis=1), eid, -1).astype(jnp.int32)


class LazyResult(NamedTuple):
  """LazySP's plan with the edges it evaluated and the costs it knew at the end."""

  plan: Plan
  evaluations: jax.Array  # () int32 edges evaluated
  rounds: jax.Array  # () int32 plan/evaluate rounds
  cost_estimate: jax.Array  # (E,) costs known at the end (evaluated or optimistic)
  evaluated: jax.Array  # (E,) bool
  belief: Optional[jax.Array] = None  # (E,) a caller's per-edge judgement (risk.superedge_plan)


def lazy_plan(
    graph: Graph,
    start,
    goal,
    optimistic_cost,
    evaluate: Callable,
    heuristic_weight=1.0,
    max_path_len: int = 128,
    max_rounds: int = 64,
    evaluated=None,
    cost_estimate=None,
    eval_batch: int = None,
    search: str = "astar",
) -> LazyResult:
  """LazySP: plan on optimistic costs, evaluate the path's unevaluated edges in one batch,
  update, and replan until the best path is fully evaluated.

  ``evaluate(edge_ids (B,), mask (B,)) -> costs (B,)`` is the batched edge evaluator (e.g.
  the SuperEdge classifier on edge height fields); only masked entries are used. ``B`` is
  ``eval_batch``: each round evaluates the first ``B`` unevaluated edges of the path in path
  order (LazySP's "forward" selector); ``None`` means all of them (``B = max_path_len - 1``).
  The evaluator's work per round is B edges whatever the mask, so a B near the usual number
  of path edges saves work when the padded path bound is long. The result is optimal for any
  B once the path is fully evaluated (``rounds < max_rounds``).
  Each true cost must be >= its optimistic cost for the result to be optimal.
  ``evaluated`` / ``cost_estimate`` carry knowledge from an earlier call (replanning).
  ``search``: each round's shortest path by ``"astar"`` (:func:`astar`, with
  ``heuristic_weight``) or ``"sweep"`` (:func:`sweep_plan`, which needs no heuristic): the same
  plans wherever the shortest path is unique.
  """
  if search not in SEARCHES:
    raise ValueError(f"lazy_plan: search must be one of {SEARCHES}, got {search!r}")
  nb = max_path_len - 1 if eval_batch is None else int(eval_batch)
  if not 1 <= nb <= max_path_len - 1:
    raise ValueError(
        f"lazy_plan: eval_batch must be in [1, max_path_len - 1 = {max_path_len - 1}], got {eval_batch!r}"
    )
  e = graph.num_edges
  est0 = jnp.asarray(optimistic_cost if cost_estimate is None else cost_estimate, jnp.float32)
  ev0 = jnp.zeros((e,), bool) if evaluated is None else evaluated

  def plan(est):
    if search == "sweep":
      return sweep_plan(graph, start, goal, est, max_path_len)
    return astar(graph, start, goal, est, heuristic_weight, max_path_len)

  def cond(s):
    est, ev, p, n_eval, rounds, done = s
    return ~done & (rounds < max_rounds)

  def body(s):
    est, ev, p, n_eval, rounds, _ = s
    pe = p.edges
    need = (pe >= 0) & ~ev[jnp.maximum(pe, 0)] & p.found
    if nb < need.shape[0]:  # the first nb needed edges, in path order (a stable sort keeps it)
      sel = jnp.argsort(~need, stable=True)[:nb]
      pe, need = pe[sel], need[sel]
    costs = evaluate(jnp.maximum(pe, 0), need)
    tgt = jnp.where(need, pe, e)
    est = est.at[tgt].set(costs, mode="drop")
    ev = ev.at[tgt].set(True, mode="drop")
    n_eval = n_eval + jnp.sum(need).astype(jnp.int32)
    p_new = plan(est)
    still = (p_new.edges >= 0) & ~ev[jnp.maximum(p_new.edges, 0)]
    done = ~p_new.found | ~jnp.any(still)
    return est, ev, p_new, n_eval, rounds + 1, done

  p0 = plan(est0)
  done0 = ~p0.found | ~jnp.any((p0.edges >= 0) & ~ev0[jnp.maximum(p0.edges, 0)])
  est, ev, p, n_eval, rounds, _ = jax.lax.while_loop(
      cond, body, (est0, ev0, p0, jnp.int32(0), jnp.int32(0), done0)
  )
  return LazyResult(p, n_eval, rounds, est, ev)
