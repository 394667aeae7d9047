"""Batched A* plans per second, and lazy (LazySP) versus full edge evaluation counts.

  python -m benchmarks.bench_planning --config.envs=64 --config.nodes=500,1000
  python -m benchmarks.bench_planning --config.envs=4096 --config.nodes=500,1000,2000 --config.out=bench_planning.json

Each env plans from the centre node to its own random border goal. Edge costs: length times
a per-env risk multiplier (30% of edges cost 1 + Exp(2) times their length, 5% are blocked),
standing in for the classifier's costs. "full" evaluates every edge then plans once; "lazy"
evaluates only the edges the current best path uses until that path is fully evaluated.
"""

from __future__ import annotations


import jax
import jax.numpy as jnp
import ml_collections

from experiments.common import print_device, run_config_app, save_results, timed
from superedge_jax.planning import graph as planning_graph
from superedge_jax.planning import planner


def bench(n_envs, n_nodes, half_extent=10.0, max_path_len=128, seed=0):
  graph = planning_graph.build_graph(
      half_extent, planning_graph.GraphConfig(num_nodes=n_nodes, k=8)
  )
  k_goal, k_risk, k_mask, k_block = jax.random.split(jax.random.key(seed), 4)
  goals = jax.vmap(lambda k: planning_graph.sample_goal(k, graph))(jax.random.split(k_goal, n_envs))
  starts = jnp.zeros(n_envs, jnp.int32)
  e = graph.num_edges
  risky = jax.random.uniform(k_mask, (n_envs, e)) < 0.3
  mult = 1.0 + jnp.where(risky, jax.random.exponential(k_risk, (n_envs, e)) * 2.0, 0.0)
  true = graph.edge_length[None] * mult
  true = jnp.where(jax.random.uniform(k_block, (n_envs, e)) < 0.05, jnp.inf, true)

  naive = jax.jit(
      jax.vmap(
          lambda s, g: planner.astar(graph, s, g, graph.edge_length, max_path_len=max_path_len)
      )
  )
  full = jax.jit(jax.vmap(lambda s, g, c: planner.astar(graph, s, g, c, max_path_len=max_path_len)))
  lazy = jax.jit(
      jax.vmap(
          lambda s, g, c: planner.lazy_plan(
              graph, s, g, graph.edge_length, lambda ids, m: c[ids], max_path_len=max_path_len
          )
      )
  )
  c_naive, t_naive, p_naive = timed(naive, starts, goals)
  c_full, t_full, p_full = timed(full, starts, goals, true)
  c_lazy, t_lazy, r_lazy = timed(lazy, starts, goals, true, repeats=1)
  found = p_full.found
  same = jnp.where(found, jnp.abs(r_lazy.plan.cost - p_full.cost) <= 1e-4 * p_full.cost, True)
  return {
      "envs": n_envs,
      "nodes": n_nodes,
      "edges": int(e),
      "naive_plans_per_s": n_envs / t_naive,
      "full_cost_plans_per_s": n_envs / t_full,
      "lazy_plans_per_s": n_envs / t_lazy,
      "compile_s": c_naive + c_full + c_lazy,
      "lazy_mean_evaluations": float(jnp.mean(r_lazy.evaluations)),
      "lazy_mean_rounds": float(jnp.mean(r_lazy.rounds)),
      "full_evaluations": int(e),
      "lazy_same_cost_fraction": float(jnp.mean(same)),
      "found_fraction": float(jnp.mean(found)),
      "mean_expanded_naive": float(jnp.mean(p_naive.expanded)),
  }


def get_config() -> ml_collections.ConfigDict:
  """The benchmark's settings: ``--config.<key>=<value>``."""
  return ml_collections.ConfigDict(
      {"envs": 64, "nodes": "500,1000", "out": ""}  # JSON file for the rows
  )


def main(args):
  info = print_device()
  rows = []
  for n in [int(x) for x in args.nodes.split(",")]:
    r = bench(args.envs, n)
    rows.append(r)
    print(
        f"envs={r['envs']} nodes={n:5d} edges={r['edges']:6d}  naive {r['naive_plans_per_s']:10.0f}/s  "
        f"full {r['full_cost_plans_per_s']:10.0f}/s  lazy {r['lazy_plans_per_s']:10.0f}/s  "
        f"lazy evals {r['lazy_mean_evaluations']:.1f} vs {r['full_evaluations']} "
        f"(same cost {r['lazy_same_cost_fraction']:.3f})",
        flush=True,
    )
  save_results(args.out, info, rows)


if __name__ == "__main__":
  run_config_app(get_config(), main)
