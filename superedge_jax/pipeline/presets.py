"""Presets of the main job (``experiments/pipeline.py``, console command ``superedge``).

- ``cpu_demo`` (default): the whole study on a 2-core CPU in about ten minutes;
- ``tiny``: seconds-to-minutes, for the test suite;
- ``gpu``: thousands of envs, the full study on one GPU;
- ``paper``: the paper's data sizes (796 train / 400 test examples drawn from the collection)
  and then the same study on all collected data.
"""
from __future__ import annotations

import dataclasses

import ml_collections

from superedge_jax.rollout import collect as C

PRESETS = ("cpu_demo", "tiny", "gpu", "paper")
PRESET_HELP = {
    "cpu_demo": "the whole study on a 2-core CPU: 16 envs, 2 train + 1 test chunks of 30 s (about 7 min)",
    "tiny": "2 envs, seconds of simulated time: the test suite's end-to-end run",
    "gpu": "4,096 envs, 12 train + 4 test chunks of 40 s, five classifiers: the full study on one GPU",
    "paper": "the paper's sizes (796 train / 400 test examples drawn from the data), then all data",
}


def collect_sections():
  """The collection config sections (same keys as ``experiments/configs/collect.py``): every
  field of :class:`superedge_jax.rollout.collect.CollectConfig` and of its stage configs at
  its default, the one source of these defaults, except the main job's chunk (16 envs, 30
  replans)."""
  d = C.CollectConfig()
  c = ml_collections.ConfigDict()
  c.collect = ml_collections.ConfigDict({f.name: getattr(d, f.name) for f in dataclasses.fields(d)
                                         if f.name not in C.SECTIONS})
  c.collect.update({"num_envs": 16, "replans_per_chunk": 30})
  for name in C.SECTIONS:
    c[name] = ml_collections.ConfigDict(dataclasses.asdict(getattr(d, name)))
  return c


def get_config(preset: str = "cpu_demo") -> ml_collections.ConfigDict:
  preset = preset or "cpu_demo"
  if preset not in PRESETS:
    raise ValueError(f"unknown pipeline preset {preset!r}; known: {PRESETS}")
  c = collect_sections()
  c.preset = preset
  c.run_dir = f"runs/{preset}"
  c.seed = 0
  c.policy = ""                 # locomotion policy .npz ("" = the shipped policy)
  c.compile_cache = ""          # "" = ~/.cache/superedge_jax/jax
  c.test_terrain = "test"       # held-out terrain distribution of the test set
  c.train_chunks = 2
  c.test_chunks = 1
  c.studies = "all"             # "796:400,all": train/test subsets drawn from the data, "all" = everything
  c.models = "cnn,one_conv,mlp,linear"
  c.ceiling = False             # also train the models on the terrain's own heights (the privileged ceiling)
  c.train = ml_collections.ConfigDict({
      "epochs": 15, "batch_size": 128, "devices": 0, "learning_rate": 2e-3, "weight_decay": 1e-4,
      "loss": "bce", "pos_weight": "balanced", "patience": 5, "val_fraction": 0.2, "seed": 0,
      "label": "failure",       # positives: "failure" (fell or stuck, as collected), "fall" (falls only) or "blame"
      "target": "cost",         # loss "mse" learns: "cost" (failure cost), "energy" (J/m) or "tracking" (m/s)
      "heights": "observed",    # "observed" (the robot's point memory) or "true" (the terrain itself: the ceiling)
      "val_split": "rollout",   # validation split: "rollout" (each rollout's edges on one side) or "example"
  })
  c.spec = ml_collections.ConfigDict({
      "height_scale": 0.3, "use_counts": True, "count_scale": 8.0, "distance_scale": 5.0, "cost_scale": 10000.0,
  })
  c.video = ml_collections.ConfigDict({"enabled": True, "robots": 3, "seconds": 6.0, "width": 320, "height": 240,
                                       "fps": 10})
  if preset == "tiny":
    c.collect.terrain, c.test_terrain = "tiny_train", "tiny_test"
    c.collect.update({"num_envs": 2, "replans_per_chunk": 3, "control_per_replan": 10, "lidar_every": 5,
                      "sample_every": 5, "rollout_timeout_s": 0.6, "max_path_len": 24})
    c.lidar.azimuth_steps = 24
    c.lidar.max_range = 5.0
    c.memory.capacity = 1024
    c.graph.num_nodes = 60
    c.graph.goal_band = 1.0
    c.edges.min_samples = 2
    c.train_chunks, c.test_chunks = 1, 1
    c.models = "linear"
    c.train.update({"epochs": 2, "batch_size": 8})
    c.video.update({"robots": 1, "seconds": 0.4, "width": 64, "height": 48})
  elif preset == "gpu":
    c.collect.num_envs = 4096
    c.collect.replans_per_chunk = 40
    c.train_chunks, c.test_chunks = 12, 4
    c.models = "cnn,one_conv,mlp,linear,rescnn"
    c.train.update({"epochs": 30, "batch_size": 1024})
  elif preset == "paper":
    c.collect.num_envs = 1024
    c.train_chunks, c.test_chunks = 4, 2
    c.studies = "796:400,all"
    c.models = "cnn,one_conv,mlp,linear,rescnn"
    c.train.update({"epochs": 30, "batch_size": 128})
  return c
