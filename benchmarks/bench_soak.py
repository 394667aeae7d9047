"""Soak benchmark of the collection loop: many small chunks of the tiny preset's collection,
the resident memory after each one.

  python -m benchmarks.bench_soak --config.chunks=60 --config.out=runs/soak      # CPU, tiny shapes

Writes ``<out>/soak.json``: per-chunk wall time and RSS, rollouts ended, and the RSS growth per
chunk fitted over the second half of the run (after compilation and the allocator's warm-up).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import ml_collections
import numpy as np

from experiments.common import define_config, enable_compile_cache, policy_from_flag, print_device, run_app
from superedge_jax.core.files import write_json
from superedge_jax.pipeline import presets
from superedge_jax.rollout import collect


def get_config() -> ml_collections.ConfigDict:
  """The benchmark's config."""
  return ml_collections.ConfigDict(
      {"chunks": 60, "envs": 4, "replans": 4, "out": "runs/soak", "policy": "zero"}
  )  # "zero": the standing stand-in; "" the shipped policy


def soak(c, policy, device: dict) -> dict:
  """Runs the soak (see the module doc) with ``policy``; returns what ``soak.json`` holds."""
  t = presets.get_config("tiny")
  t.collect.update(
      {
          "num_envs": int(c.envs),
          "replans_per_chunk": int(c.replans),
          "rollout_timeout_s": min(
              0.6, int(c.replans) * collect.replan_period_s(collect.config_from_dict(t))
          ),
      }
  )
  cfg = collect.config_from_dict(t)
  out = Path(c.out)
  shutil.rmtree(out / "dataset", ignore_errors=True)
  col = collect.make_collector(policy, cfg)
  st = collect.collect(
      col, out / "dataset", int(c.chunks), seed=0, progress=False, log=lambda *_: None
  )["this_run"]
  rss = np.array([s["rss_mb"] for s in st], float)
  half = len(st) // 2
  slope = (
      float(np.polyfit(np.arange(half, len(st)), rss[half:], 1)[0])
      if len(st) - half >= 2
      else float("nan")
  )
  rollouts = sum(sum(v for k, v in s["rollouts"].items() if k != "RUNNING") for s in st)
  res = {
      "device": device,
      "chunks": len(st),
      "envs": int(c.envs),
      "rollouts_ended": int(rollouts),
      "examples": int(sum(s["examples"] for s in st)),
      "rss_mb_first": float(rss[0]),
      "rss_mb_last": float(rss[-1]),
      "rss_mb_max": float(rss.max()),
      "rss_growth_mb_per_chunk_second_half": slope,
      "wall_s_per_chunk_median": float(np.median([s["wall_s"] for s in st[1:]]))
      if len(st) > 1
      else None,
      "per_chunk": [
          {"chunk": s["chunk"], "rss_mb": s["rss_mb"], "wall_s": s["wall_s"]} for s in st
      ],
  }
  write_json(out / "soak.json", res)
  return res


_CONFIG = define_config(get_config())


def main(argv):
  del argv
  c = _CONFIG.value
  enable_compile_cache("")  # the default cache folder
  res = soak(c, policy_from_flag(c.policy), print_device())
  print(json.dumps({k: v for k, v in res.items() if k != "per_chunk"}, indent=2))


if __name__ == "__main__":
  run_app(main)
