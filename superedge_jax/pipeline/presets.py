"""Presets of the main job (``experiments/pipeline.py``, console command ``superedge``).

- ``cpu_demo`` (default): the whole study on a 2-core CPU in about 9 minutes (7 with a warm
  compile cache);
- ``tiny``: a smoke run of every stage in about a minute once compiled (a stand-in policy whose
  robots fall when turned left, so that both classes occur);
- ``gpu``: thousands of envs, the full study on one GPU;
- ``paper``: the paper's data sizes (796 train / 400 test examples drawn from the collection)
  and then the same study on all collected data.
"""

from __future__ import annotations


import ml_collections

from superedge_jax.classifier.study import training_sections
from superedge_jax.rollout import config as rollout_config

PRESETS = ("cpu_demo", "tiny", "gpu", "paper")
PRESET_HELP = {
    "cpu_demo": "the whole study on a 2-core CPU: 16 envs, 2 train + 1 test chunks of 30 s, 3 models x 3 seeds",
    "tiny": "8 envs of a stand-in policy that falls when turned left, a second of simulated time: a smoke run of every stage",
    "gpu": "4,096 envs, 12 train + 4 test chunks of 40 s, five classifiers: the full study on one GPU",
    "paper": "the paper's sizes (796 train / 400 test examples drawn from the data), patches and input, then all data",
}


def collect_sections():
  """The collection config sections (same keys as ``experiments/configs/collect.py``): every
  field of :class:`superedge_jax.rollout.collect.CollectConfig` and of its stage configs at
  its default, the one source of these defaults, except the main job's chunk (16 envs, 30
  replans)."""
  return rollout_config.to_sections(num_envs=16, replans_per_chunk=30)


def get_config(preset: str = "cpu_demo") -> ml_collections.ConfigDict:
  """The main job's config: ``cpu_demo``'s keys, then the keys ``preset`` changes
  (:data:`PRESET_CHANGES`)."""
  preset = preset or "cpu_demo"
  if preset not in PRESETS:
    raise ValueError(f"unknown pipeline preset {preset!r}; known: {PRESETS}")
  c = collect_sections()
  # the joint traces (19 numbers an env per 0.1 s sample): the GIF draws training chunk 0's
  # robots from them, and the collection's program is the same whether the GIF is on or off
  c.collect.trace = True
  c.preset = preset  # the preset these defaults came from
  c.run_dir = f"runs/{preset}"  # the run folder (resumed where it holds chunks)
  c.seed = 0  # the collection's seed (chunk keys from it and the chunk index)
  c.policy = ""  # locomotion policy .npz ("" = the shipped policy)
  c.compile_cache = ""  # "" = ~/.cache/superedge_jax/jax
  # compile the collection programs in a background thread while the chunks run (off in tiny:
  # the suite's two workers keep both cores busy, where a third thread only adds contention)
  c.compile_ahead = True
  c.test_terrain = "test"  # held-out terrain distribution of the test set
  c.train_chunks = 2  # chunks collected on the training mixture
  c.test_chunks = 1  # chunks collected on the held-out test terrains
  c.studies = "all"  # "796:400,all": train/test subsets drawn from the data, "all" = everything
  c.models = "cnn,mlp,rescnn"  # the models trained (classifier.models.MODELS)
  c.ceiling = False  # also train the models on the terrain's own heights (the privileged ceiling)
  c.update(training_sections())  # train and spec: the classifier study's, one source
  # the GIF: training chunk 0's first `robots` robots, the first `seconds` of their first
  # rollouts (the collection records the joint traces); background: rendered in a thread while
  # the classifiers train (off in tiny, as compile_ahead is)
  c.video = ml_collections.ConfigDict(
      {
          "enabled": True,  # write rollouts.gif
          "robots": 3,  # robots drawn side by side
          "seconds": 6.0,  # of their first rollouts
          "width": 320,  # pixels per robot
          "height": 240,  # pixels
          "fps": 10,  # frames per second (one frame per 0.1 s sample)
          "background": True,  # rendered in a thread while the classifiers train
      }
  )
  for key, value in PRESET_CHANGES[preset].items():
    set_key(c, key, value)
  return c


def set_key(c, dotted: str, value) -> None:
  """Sets config ``c``'s key ``dotted`` (``"collect.num_envs"``) to ``value``."""
  *path, leaf = dotted.split(".")
  for part in path:
    c = c[part]
  c[leaf] = value


# each preset as the keys it changes from cpu_demo (dotted, as --config.<key> overrides them)
PRESET_CHANGES = {
    "cpu_demo": {},
    "tiny": {
        "compile_ahead": False,
        "collect.terrain": "tiny_train",
        "test_terrain": "tiny_test",
        # the suite's end-to-end run scans with the lidar alone (a smaller program); the cameras'
        # scan into memory is checked in tests/test_cameras.py
        "collect.sensors": "lidar",
        # robots that stand, and fall once turned left: both classes in a second of simulated time
        "policy": "fold_left",
        "collect.num_envs": 8,
        "collect.replans_per_chunk": 3,
        "collect.control_per_replan": 10,
        "collect.lidar_every": 5,
        "collect.rollout_timeout_s": 0.5,
        "collect.max_path_len": 24,
        "lidar.azimuth_steps": 24,
        "lidar.max_range": 5.0,
        "memory.capacity": 1024,
        "graph.num_nodes": 60,
        "graph.goal_band": 1.0,
        "edges.min_samples": 2,
        "train_chunks": 1,
        "models": "linear",
        "train.epochs": 2,
        "train.batch_size": 8,
        "train.seeds": 1,
        "train.bootstrap": 200,
        # a handful of edges: too few for the full-strength trees' validation split
        "train.baselines": "variance,lookahead,tree",
        "video.robots": 1,
        "video.background": False,
        "video.seconds": 0.4,
        "video.width": 64,
        "video.height": 48,
    },
    "gpu": {
        "collect.num_envs": 4096,
        "collect.replans_per_chunk": 40,
        "train_chunks": 12,
        "test_chunks": 4,
        "models": "cnn,one_conv,mlp,linear,rescnn",
        "train.batch_size": 1024,
    },
    "paper": {  # the paper's patches and input too: world-aligned, heights against the base, no mask
        "collect.num_envs": 1024,
        "train_chunks": 4,
        "test_chunks": 2,
        "studies": "796:400,all",
        "models": "cnn,one_conv,mlp,linear",
        "collect.sensors": "lidar",  # the paper's robot scans with its lidar only
        "edges.frame": "world",
        "spec.encoding": "paper",
        "spec.stats": False,
        "train.augment": "none",
    },
}
