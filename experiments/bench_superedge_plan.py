"""One SuperEdge replan of many robots (LazySP with a trained classifier on edge height
fields from each robot's point memory), for several ``eval_batch`` values, against the
naive length-cost A* of the same robots in the same run.

  python -m experiments.bench_superedge_plan --classifier=runs/cpu_demo/studies/all/checkpoints/cnn --envs 16
  python -m experiments.bench_superedge_plan --classifier=runs/gpu/studies/all/checkpoints/cnn --envs 1024,4096

Each robot stands at the terrain centre (the main job's 400-node graph over the 20 m
square) with its own fractal terrain (difficulty 0.5) and a full memory of ``--points``
points spread uniformly over a 10 m radius, planning to its own border goal.
"""
from __future__ import annotations

import argparse

import jax
import jax.numpy as jnp

from experiments.common import print_device, save_results, timed
from superedge_jax.perception import edges as ED
from superedge_jax.planning import graph as GR
from superedge_jax.navigation import edge_model
from superedge_jax.planning import risk as NV
from superedge_jax.planning import planner as PL
from superedge_jax.sim import terrain as T
from superedge_jax.classifier import train as TRN


def robots(key, n, points, graph, size=(10.0, 10.0), cell=0.1):
  shape = T.grid_shape(size, cell)

  def one(k):
    k_t, k_r, k_a, k_g = jax.random.split(k, 4)
    hf = T.make_heightfield(T.generate("fractal", k_t, 0.5, shape, size, cell), size, cell)
    r = 10.0 * jnp.sqrt(jax.random.uniform(k_r, (points,)))
    a = jax.random.uniform(k_a, (points,), minval=-jnp.pi, maxval=jnp.pi)
    x = jnp.clip(r * jnp.cos(a), -size[0], size[0])
    y = jnp.clip(r * jnp.sin(a), -size[1], size[1])
    pts = jnp.stack([x, y, T.height_at(hf, x, y)], -1)
    return pts, T.height_at(hf, 0.0, 0.0) + 0.55, GR.sample_goal(k_g, graph)

  return jax.vmap(one)(jax.random.split(key, n))


def bench(n_envs, batches, predict, points=16384, max_path_len=64, seed=0):
  graph = GR.build_graph((10.0, 10.0), GR.GraphConfig(num_nodes=400))
  pts, ref_z, goals = jax.jit(lambda k: robots(k, n_envs, points, graph))(jax.random.key(seed))
  valid = jnp.ones(pts.shape[:2], bool)
  start = GR.nearest_node(graph, jnp.zeros(2))
  model = edge_model.classifier_edge_model(predict)
  ecfg = ED.EdgeConfig()
  naive = jax.jit(jax.vmap(lambda g: PL.astar(graph, start, g, graph.edge_length, max_path_len=max_path_len)))
  c_n, t_n, p_n = timed(naive, goals)
  row = {"envs": n_envs, "points": points, "edges": int(graph.num_edges), "naive_s": t_n, "variants": []}
  for b in batches:
    nav = NV.NavConfig(eval_batch=b)
    plan = jax.jit(jax.vmap(lambda p, v, z, g: NV.superedge_plan(graph, p, v, jnp.zeros(2), z, start, g, model, ecfg,
                                                                  nav, max_path_len=max_path_len)))
    c, t, r = timed(plan, pts, valid, ref_z, goals, repeats=2)
    v = {"eval_batch": b, "compile_s": c, "replan_s": t, "x_naive": t / t_n,
         "evaluations_mean": float(jnp.mean(r.evaluations)), "rounds_mean": float(jnp.mean(r.rounds)),
         "rounds_max": int(jnp.max(r.rounds)), "path_cost_mean": float(jnp.mean(r.plan.cost)),
         "found_fraction": float(jnp.mean(r.plan.found))}
    row["variants"].append(v)
    print(f"envs={n_envs} eval_batch={b:3d}: one replan of all envs {t * 1e3:9.1f} ms ({t / t_n:7.0f}x naive "
          f"{t_n * 1e3:.2f} ms), evaluations {v['evaluations_mean']:.1f}, rounds mean {v['rounds_mean']:.1f} "
          f"max {v['rounds_max']}, path cost {v['path_cost_mean']:.3f}", flush=True)
  return row


def main(argv=None):
  ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  ap.add_argument("--classifier", required=True, help="classifier checkpoint folder (train.save_classifier)")
  ap.add_argument("--envs", default="16")
  ap.add_argument("--batches", default="63,16,8", help="eval_batch values (63 = every path edge of a 64-node path)")
  ap.add_argument("--points", type=int, default=16384)
  ap.add_argument("--out", default=None)
  args = ap.parse_args(argv)
  info = print_device()
  predict, _, _ = TRN.load_classifier(args.classifier)
  rows = [bench(int(n), [int(b) for b in args.batches.split(",")], predict, args.points)
          for n in args.envs.split(",")]
  save_results(args.out, info, rows)


if __name__ == "__main__":
  main()
