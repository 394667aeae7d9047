"""One SuperEdge replan of many robots (LazySP with a trained classifier on edge height
fields from each robot's point memory) under several planner settings, against the naive
length-cost A* of the same robots in the same run.

  python -m benchmarks.bench_superedge_plan --config.classifier=runs/cpu_demo/studies/all/checkpoints/cnn --config.envs=16
  python -m benchmarks.bench_superedge_plan --config.classifier=runs/gpu/studies/all/checkpoints/cnn --config.envs=1024,4096

``config.variants``: ';'-separated NavConfig settings (``key=value`` joined by commas, e.g.
``binning=per_edge,eval_batch=16``: the paper's per-edge binning; ``prefetch=128``: the 128
edges nearest the robot judged before the first plan; ``prefetch=100000``: every edge judged
once in one batch, then one A*; ``settle_unobserved=true``: edges under ``min_points`` points
not judged). Every variant's plans are checked
against the first one's (same nodes where both converged) and the rounds it took.

Each robot stands at the terrain centre (the main job's 400-node graph over the 20 m
square) with its own fractal terrain (``config.difficulty``, default 0.5) and a full memory of ``config.points``
points spread uniformly over a 10 m radius, planning to its own border goal.
"""

from __future__ import annotations

import sys


import hashlib

import jax
import jax.numpy as jnp
import ml_collections
import numpy as np

from experiments.common import print_device, run_config_app, save_results, timed
from superedge_jax.perception import edges
from superedge_jax.planning import edge_bins
from superedge_jax.planning import graph as planning_graph
from superedge_jax.navigation import edge_model
from superedge_jax.planning import risk
from superedge_jax.planning import planner
from superedge_jax.sim import terrain
from superedge_jax.classifier import checkpoints as classifier_checkpoints


def robots(key, n, points, graph, size=(10.0, 10.0), cell=0.1, difficulty=0.5):
  shape = terrain.grid_shape(size, cell)

  def one(k):
    k_t, k_r, k_a, k_g = jax.random.split(k, 4)
    hf = terrain.make_heightfield(
        terrain.generate("fractal", k_t, difficulty, shape, size, cell), size, cell
    )
    r = 10.0 * jnp.sqrt(jax.random.uniform(k_r, (points,)))
    a = jax.random.uniform(k_a, (points,), minval=-jnp.pi, maxval=jnp.pi)
    x = jnp.clip(r * jnp.cos(a), -size[0], size[0])
    y = jnp.clip(r * jnp.sin(a), -size[1], size[1])
    pts = jnp.stack([x, y, terrain.height_at(hf, x, y)], -1)
    return pts, terrain.height_at(hf, 0.0, 0.0) + 0.55, planning_graph.sample_goal(k_g, graph)

  return jax.vmap(one)(jax.random.split(key, n))


def parse_variant(text: str) -> dict:
  import dataclasses

  fields = {f.name: f for f in dataclasses.fields(risk.NavConfig)}
  out = {}
  for item in [i for i in text.split(",") if i.strip()]:
    k, _, v = item.partition("=")
    k = k.strip()
    if k == "env_batch" and v.strip().isdigit():
      out[k] = int(v)
      continue
    if k not in fields or not v:
      raise SystemExit(
          f"config.variants: {item!r} is not key=value with key one of "
          f"{sorted([*fields, 'env_batch'])}"
      )
    kind = type(getattr(risk.NavConfig, k))
    if kind is bool and v not in ("true", "false"):
      raise SystemExit(f"config.variants: {item!r}: {k} is true or false")
    out[k] = v if k == "binning" else (v == "true") if kind is bool else kind(v)
  return out


def bench(n_envs, variants, predict, points=16384, max_path_len=64, seed=0, difficulty=0.5):
  graph = planning_graph.build_graph((10.0, 10.0), planning_graph.GraphConfig(num_nodes=400))
  pts, ref_z, goals = jax.jit(lambda k: robots(k, n_envs, points, graph, difficulty=difficulty))(
      jax.random.key(seed)
  )
  valid = jnp.ones(pts.shape[:2], bool)
  start = planning_graph.nearest_node(graph, jnp.zeros(2))
  model = edge_model.classifier_edge_model(predict)
  ecfg = edges.EdgeConfig()
  naive = jax.jit(
      jax.vmap(
          lambda g: planner.astar(graph, start, g, graph.edge_length, max_path_len=max_path_len)
      )
  )
  c_n, t_n, p_n = timed(naive, goals)
  row = {
      "envs": n_envs,
      "points": points,
      "edges": int(graph.num_edges),
      "naive_s": t_n,
      "variants": [],
  }
  bins = edge_bins.build_edge_bins(graph, ecfg)
  row["stages_s"] = stage_times(graph, bins, ecfg, model, pts, valid, ref_z, start, goals)
  print(
      f"envs={n_envs} stages of a replan, each over all envs: "
      + ", ".join(f"{k} {v * 1e3:.1f} ms" for k, v in row["stages_s"].items()),
      flush=True,
  )
  first = None
  for text, kw in variants:
    kw = dict(kw)
    env_batch = kw.pop("env_batch", 0)
    nav = risk.NavConfig(**kw).validate()

    def plan_one(p, v, z, g, nav=nav):
      return risk.superedge_plan(
          graph, p, v, jnp.zeros(2), z, start, g, model, ecfg, nav, max_path_len, bins=bins
      )

    plan = jax.jit(lambda *xs, one=plan_one, b=env_batch: risk.plan_envs(one, xs, b))
    c, t, r = timed(plan, pts, valid, ref_z, goals, repeats=2)
    done = r.rounds < nav.max_rounds
    if first is None:
      first = (r, done)
    both = done & first[1]
    same = bool(jnp.all(jnp.where(both[:, None], r.plan.nodes == first[0].plan.nodes, True)))
    v = {
        "variant": text,
        "settings": kw,
        "compile_s": c,
        "replan_s": t,
        "x_naive": t / t_n,
        "evaluations_mean": float(jnp.mean(r.evaluations)),
        "rounds_mean": float(jnp.mean(r.rounds)),
        "rounds_max": int(jnp.max(r.rounds)),
        "converged_fraction": float(jnp.mean(done)),
        "same_plans_as_first_where_both_converged": same,
        "path_cost_mean": float(jnp.mean(r.plan.cost)),
        # the plans' nodes, hashed: equal across runs and code versions means the same plans
        "plans_sha1": hashlib.sha1(np.asarray(r.plan.nodes).tobytes()).hexdigest(),
        "found_fraction": float(jnp.mean(r.plan.found)),
    }
    row["variants"].append(v)
    print(
        f"envs={n_envs} {text:40s}: one replan of all envs {t * 1e3:9.1f} ms ({t / t_n:6.0f}x naive "
        f"{t_n * 1e3:.2f} ms), evaluations {v['evaluations_mean']:.1f}, rounds mean {v['rounds_mean']:.1f} "
        f"max {v['rounds_max']} (converged {v['converged_fraction']:.0%}), same plans {same}, "
        f"path cost {v['path_cost_mean']:.3f}",
        flush=True,
    )
  return row


def stage_times(graph, bins, ecfg, model, pts, valid, ref_z, start, goals, judged=256) -> dict:
  """Warm seconds of a replan's stages, each alone over every env: binning every edge's field
  from the memory (``binning``), the classifier on ``judged`` edges of each env (``judge``),
  one dense sweep and one A* on the edge lengths (``sweep``, ``astar``)."""
  xy = jnp.zeros(2)
  fields = jax.jit(
      jax.vmap(lambda p, v, z: edge_bins.all_edge_fields(bins, graph, p, v, xy, z, ecfg))
  )
  _, t_bin, f = timed(fields, pts, valid, ref_z, repeats=2)
  k = min(int(judged), graph.num_edges)
  dist = jnp.ones((pts.shape[0], k))
  judge = jax.jit(jax.vmap(lambda h, c, d: model.predict(h, c, d)))
  _, t_judge, _ = timed(judge, f.heights[:, :k], f.counts[:, :k], dist, repeats=2)
  cost = graph.edge_length
  sweep = jax.jit(jax.vmap(lambda g: planner.sweep_plan(graph, start, g, cost, 64)))
  astar = jax.jit(jax.vmap(lambda g: planner.astar(graph, start, g, cost, max_path_len=64)))
  _, t_sweep, _ = timed(sweep, goals, repeats=2)
  _, t_astar, _ = timed(astar, goals, repeats=2)
  return {"binning": t_bin, f"judge_{k}": t_judge, "sweep": t_sweep, "astar": t_astar}


def get_config() -> ml_collections.ConfigDict:
  """The benchmark's settings: ``--config.<key>=<value>``."""
  return ml_collections.ConfigDict(
      {
          "classifier": "",  # classifier checkpoint folder (classifier_checkpoints.save_classifier)
          "envs": "16",
          # ';'-separated NavConfig settings, the first the reference (eval_batch 63: every path edge
          # of a 64-node path)
          "variants": "binning=per_edge,eval_batch=16;eval_batch=16;eval_batch=63;prefetch=128,eval_batch=63",
          "points": 16384,
          "difficulty": 0.5,  # fractal terrain difficulty (1: the roughest)
          "out": "",  # JSON file for the rows
      }
  )


def main(args):
  if not args.classifier:
    sys.exit(
        "bench_superedge_plan: error: config.classifier (a classifier checkpoint folder) is required"
    )
  info = print_device()
  predict, _, _ = classifier_checkpoints.load_classifier(args.classifier)
  variants = [(v.strip(), parse_variant(v)) for v in args.variants.split(";")]
  rows = [
      bench(int(n), variants, predict, args.points, difficulty=args.difficulty)
      for n in args.envs.split(",")
  ]
  save_results(args.out, info, rows)


if __name__ == "__main__":
  run_config_app(get_config(), main)
