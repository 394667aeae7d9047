"""Soak run of the collection loop: many small chunks, resident memory after each one.

  python -m experiments.soak_collect --chunks 60 --out runs/soak      # CPU, tiny shapes
Writes ``soak.json``: per-chunk wall time and RSS, rollouts done, and the RSS growth per chunk
fitted over the second half of the run (after compilation and the allocator's warm-up).
"""
import argparse
import json
import shutil
from pathlib import Path

import numpy as np

from experiments.common import enable_compile_cache, policy_from_flag, print_device, write_json
from superedge_jax.rollout import collect as C


def main():
  ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  ap.add_argument("--chunks", type=int, default=60)
  ap.add_argument("--envs", type=int, default=4)
  ap.add_argument("--replans", type=int, default=4)
  ap.add_argument("--out", default="runs/soak")
  ap.add_argument("--policy", default="zero", help="'zero' (standing stand-in) or a policy .npz ('' = shipped)")
  a = ap.parse_args()
  enable_compile_cache("")  # the default cache folder
  info = print_device()
  cfg = C.config_from_dict({
      "collect": {"num_envs": a.envs, "terrain": "tiny_train", "replans_per_chunk": a.replans,
                  "control_per_replan": 10, "lidar_every": 5, "sample_every": 5,
                  "rollout_timeout_s": min(0.6, a.replans * 0.2),  # at most a chunk (10 control steps of 0.02 s each)
                  "max_path_len": 24},
      "lidar": {"azimuth_steps": 24, "max_range": 5.0}, "memory": {"capacity": 1024},
      "graph": {"num_nodes": 60, "goal_band": 1.0}, "edges": {"min_samples": 2}})
  out = Path(a.out)
  shutil.rmtree(out / "dataset", ignore_errors=True)
  col = C.make_collector(policy_from_flag(a.policy), cfg)
  meta = C.collect(col, out / "dataset", a.chunks, seed=0, progress=False, log=lambda *_: None)
  st = meta["this_run"]
  rss = np.array([s["rss_mb"] for s in st], float)
  half = len(st) // 2
  slope = float(np.polyfit(np.arange(half, len(st)), rss[half:], 1)[0]) if len(st) - half >= 2 else float("nan")
  rollouts = sum(sum(v for k, v in s["rollouts"].items() if k != "RUNNING") for s in st)
  res = {"device": info, "chunks": len(st), "envs": a.envs, "rollouts_ended": int(rollouts),
         "examples": int(sum(s["examples"] for s in st)), "rss_mb_first": float(rss[0]), "rss_mb_last": float(rss[-1]),
         "rss_mb_max": float(rss.max()), "rss_growth_mb_per_chunk_second_half": slope,
         "wall_s_per_chunk_median": float(np.median([s["wall_s"] for s in st[1:]])) if len(st) > 1 else None,
         "per_chunk": [{"chunk": s["chunk"], "rss_mb": s["rss_mb"], "wall_s": s["wall_s"]} for s in st]}
  write_json(out / "soak.json", res)
  print(json.dumps({k: v for k, v in res.items() if k != "per_chunk"}, indent=2))


if __name__ == "__main__":
  main()
