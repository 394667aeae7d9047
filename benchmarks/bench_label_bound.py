"""The label bound's round program (``superedge_studies.label_bound.make_round``): its trace, lowering
and XLA compile times, and a warm round, under a label_bound preset's collection settings.

  python -m benchmarks.bench_label_bound                                  # the tiny preset (CPU)
  python -m benchmarks.bench_label_bound --config.preset=cpu --config.envs=16
  python -m benchmarks.bench_label_bound --config.preset=gpu --config.envs=2048 --config.replays=8

One round: ``envs`` fresh rollouts walk ``warmup`` replan periods, plan, and each plan is
replayed ``replays`` times to the rollout timeout (``rollout.replay.replay_round``). The
compile is timed once (a fresh process, no persistent compile cache), the round warm (the
best of ``repeats`` calls with other keys).
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import ml_collections

from experiments.common import run_config_app, save_results, start_policy_bench
from superedge_studies import label_bound
from superedge_jax.rollout import collect, replay


def bench(policy, preset: str, envs: int, replays: int, warmup: int, repeats: int) -> dict:
  c = label_bound.get_config(preset)
  c.envs = envs
  c.replay.replays = replays
  ccfg, _, rcfg = label_bound.validate(c)
  env = collect.make_collector(policy, ccfg).env
  periods = int(rcfg.periods) or replay.periods_to_timeout(env, warmup)
  one_round = label_bound.make_round(env, rcfg, periods)
  args = (jax.random.key(0), jnp.int32(warmup))
  t0 = time.perf_counter()
  traced = one_round.trace(*args)
  t1 = time.perf_counter()
  lowered = traced.lower()
  t2 = time.perf_counter()
  compiled = lowered.compile()
  t3 = time.perf_counter()
  jax.block_until_ready(compiled(*args))
  best = float("inf")
  for i in range(repeats):
    t = time.perf_counter()
    jax.block_until_ready(compiled(jax.random.key(i + 1), jnp.int32(warmup)))
    best = min(best, time.perf_counter() - t)
  return {
      "preset": preset,
      "envs": envs,
      "replays": replays,
      "warmup": warmup,
      "periods": periods,
      "trace_s": t1 - t0,
      "lower_s": t2 - t1,
      "compile_s": t3 - t2,
      "round_s": best,
  }


def get_config() -> ml_collections.ConfigDict:
  """The benchmark's settings: ``--config.<key>=<value>``."""
  return ml_collections.ConfigDict(
      {
          "preset": "tiny",  # label_bound preset: its collection settings and test terrain
          "envs": 2,
          "replays": 2,
          "warmup": 1,  # replan periods before the plan
          "repeats": 3,
          "policy": "",  # locomotion policy .npz ("": the shipped one)
          "out": "",  # JSON file for the row
      }
  )


def main(args):
  if args.preset not in label_bound.PRESETS:
    raise SystemExit(f"config.preset: {args.preset!r} not among {label_bound.PRESETS}")
  info, policy = start_policy_bench(args)
  r = bench(policy, args.preset, int(args.envs), int(args.replays), int(args.warmup), args.repeats)
  print(
      f"preset={r['preset']} envs={r['envs']} replays={r['replays']} warmup={r['warmup']} "
      f"periods={r['periods']}: trace {r['trace_s']:.1f} s, lower {r['lower_s']:.1f} s, "
      f"compile {r['compile_s']:.1f} s, warm round {r['round_s']:.3f} s",
      flush=True,
  )
  save_results(args.out, info, [r])


if __name__ == "__main__":
  run_config_app(get_config(), main)
