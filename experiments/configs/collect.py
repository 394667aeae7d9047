"""Config for experiments/collect.py (SuperEdge data collection).

The sections (collect, lidar, cameras, memory, edges, graph, tracker, fall) are the main job's, from
``superedge_jax.pipeline.presets.collect_sections``; the defaults here are GPU-sized. CPU smoke:
--config.collect.num_envs=2 --config.collect.replans_per_chunk=4 --config.collect.rollout_timeout_s=4 --config.num_chunks=1.
"""

import ml_collections

from superedge_jax.pipeline.presets import collect_sections


def get_config():
  c = collect_sections()
  c.out = "runs/collect/dataset"
  c.num_chunks = 10
  c.seed = 0
  c.policy = ""  # locomotion policy .npz ("" = the shipped policy; "zero": standing stand-in)
  c.compile_cache = ""  # persistent XLA cache ("" = ~/.cache/superedge_jax/jax)
  c.distributed = ml_collections.ConfigDict(
      {  # several processes / hosts (jax.distributed)
          "auto": False,
          "coordinator": "",
          "num_processes": 1,
          "process_id": 0,
          "barrier_timeout_s": 24 * 3600.0,
      }
  )
  c.collect.num_envs = 4096
  c.collect.replans_per_chunk = 40
  return c
