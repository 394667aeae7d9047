"""Rate of the full SuperEdge collection loop against physics-only stepping of the same envs.

  python -m benchmarks.bench_collect --config.envs=512,2048,8192 --config.replans=10
  python -m benchmarks.bench_collect --config.envs=2 --config.replans=2 --config.azimuths=36      # CPU smoke

Per env count: one chunk to compile, then one warm chunk (another key) timed; in the same
run, the same envs stepped physics-only (MJX substeps under PD, no policy, lidar, memory,
planning or binning) for as many control steps. Reports env control steps/s of both and
their ratio, labelled edges per minute and their positive fraction, device memory per env.
"""

from __future__ import annotations

import dataclasses
import time

import jax
import ml_collections

from benchmarks.bench_physics import make_batch
from experiments.common import device_memory_bytes, run_config_app, save_results, start_policy_bench, timed
from superedge_jax.rollout import collect
from superedge_jax.sim import scene
from superedge_jax.sim.locomotion import env


def bench(
    policy,
    n_envs,
    replans,
    azimuths,
    lidar_every,
    memory_policy,
    lidar_method="pooled",
    reset_fraction=None,
    sensors=None,
):
  base = collect.CollectConfig()
  # a chunk of `replans` replan periods (1 s each) holds rollouts of at most that long (make_collector checks it)
  cfg = dataclasses.replace(
      base,
      num_envs=n_envs,
      replans_per_chunk=replans,
      sensors=base.sensors if sensors is None else sensors,
      lidar_every=lidar_every,
      reset_fraction=base.reset_fraction if reset_fraction is None else reset_fraction,
      rollout_timeout_s=min(base.rollout_timeout_s, replans * collect.replan_period_s(base)),
      lidar=dataclasses.replace(base.lidar, azimuth_steps=azimuths, method=lidar_method),
      memory=dataclasses.replace(base.memory, policy=memory_policy),
  )
  col = collect.make_collector(policy, cfg)
  t0 = time.perf_counter()
  jax.block_until_ready(col.run_chunk(jax.random.key(0)))
  compile_s = time.perf_counter() - t0
  t0 = time.perf_counter()
  edges, samples, rolls, _ = jax.block_until_ready(col.run_chunk(jax.random.key(1)))
  loop_s = time.perf_counter() - t0
  t0 = time.perf_counter()
  lab = jax.block_until_ready(col.label(edges, samples, rolls))
  ex = collect.chunk_examples(col, edges, lab, rolls, 0)
  label_s = time.perf_counter() - t0
  mem = device_memory_bytes()
  control_steps = n_envs * replans * cfg.control_per_replan
  n_sub = env.EnvConfig().n_substeps  # the collector's physics substeps per control step
  hd, d = make_batch(col.scene, n_envs)
  phys = jax.jit(scene.batched_step(col.scene, n_sub * cfg.control_per_replan))
  _, phys_best, _ = timed(phys, hd, d, repeats=2)
  phys_rate = n_envs * cfg.control_per_replan / phys_best
  rate = control_steps / loop_s
  n = int(ex.label.size)
  return {
      "envs": n_envs,
      "replans_per_chunk": replans,
      "sensors": cfg.sensors,
      "rays_per_scan": cfg.lidar.rays_per_scan,
      "lidar_every": lidar_every,
      "lidar_method": lidar_method,
      "reset_fraction": cfg.reset_fraction,
      "memory_policy": memory_policy,
      "compile_plus_first_chunk_s": compile_s,
      "chunk_s": loop_s,
      "label_s": label_s,
      "control_steps_per_s": rate,
      "physics_only_control_steps_per_s": phys_rate,
      "ratio_full_to_physics": rate / phys_rate,
      "labelled_edges": n,
      "labelled_edges_per_min": 60 * n / (loop_s + label_s),
      "positive_fraction": float(ex.label.mean()) if n else None,
      "rollouts": collect.rollout_counts(rolls, edges),
      "memory": mem,
      "peak_bytes_per_env": mem.get("peak_bytes_in_use", 0) / n_envs,
  }


def get_config() -> ml_collections.ConfigDict:
  """The benchmark's settings: ``--config.<key>=<value>``."""
  return ml_collections.ConfigDict(
      {
          "envs": "2",
          "replans": 10,
          "azimuths": "180",
          "lidar_every": "25",  # comma-separated control steps between scans
          "memory": "ring",
          # what scans into the memory: lidar, cameras or both (default: the collection's); the
          # CPU and H100 figures in docs/benchmarks.md dated before 2026-12-21: lidar
          "sensors": collect.CollectConfig().sensors,
          "lidar_method": "pooled",  # comma-separated lidar casters (pooled, tiered, compact, traverse, columns)
          # comma-separated caster:reset_fraction pairs run instead of lidar_method (e.g.
          # compact:0,tiered:0,tiered:0.0625; reset_fraction 0: every env draws a terrain every replan)
          "variants": "",
          "policy": "",  # locomotion policy .npz ("": the shipped one)
          "out": "",  # JSON file for the rows
      }
  )


def main(args):
  info, policy = start_policy_bench(args)
  variants = (
      _variants(args.variants)
      if args.variants
      else [(m, None) for m in args.lidar_method.split(",")]
  )
  rows = []
  for az in [int(x) for x in args.azimuths.split(",")]:
    for n, (meth, rf), every in [
        (int(x), v, int(e))
        for x in args.envs.split(",")
        for v in variants
        for e in args.lidar_every.split(",")
    ]:
      r = bench(policy, n, args.replans, az, every, args.memory, meth, rf, args.sensors)
      rows.append(r)
      print(
          f"{meth:8s} reset_fraction={r['reset_fraction']:g} envs={n:5d} rays={r['rays_per_scan']:5d} lidar_every={every}  full {r['control_steps_per_s']:10.0f} ctrl-steps/s  "
          f"physics {r['physics_only_control_steps_per_s']:10.0f}  ratio {r['ratio_full_to_physics']:.2f}  "
          f"edges/min {r['labelled_edges_per_min']:9.0f}  pos {r['positive_fraction']}  "
          f"compile {r['compile_plus_first_chunk_s']:.0f}s  mem/env {r['peak_bytes_per_env'] / 2**20:.2f} MiB  "
          f"{r['rollouts']}",
          flush=True,
      )
      save_results(args.out, info, rows)


def _variants(spec: str):
  """``"compact:0,tiered:0.0625"`` -> [("compact", 0.0), ("tiered", 0.0625)]; a bad entry raises, naming it."""
  out = []
  for v in spec.split(","):
    meth, _, rf = v.partition(":")
    try:
      if not meth:
        raise ValueError
      out.append((meth, float(rf)))
    except ValueError:
      raise SystemExit(
          f"config.variants entry {v!r} is not caster:reset_fraction (e.g. tiered:0.0625)"
      ) from None
  return out


if __name__ == "__main__":
  run_config_app(get_config(), main)
