"""Console entry point ``superedge`` (= ``python -m experiments.pipeline``): the main job.

superedge                                   # cpu_demo preset, report in runs/cpu_demo/report.md
superedge --config=experiments/configs/pipeline.py:gpu --config.collect.num_envs=8192
superedge --help                            # presets, main config keys, an example
"""

from __future__ import annotations

import os
import sys

os.environ.setdefault(
    "MUJOCO_GL", "egl"
)  # headless offscreen rendering; must precede importing mujoco

PROG = "superedge"

# config keys worth naming in --help: (dotted key, what it sets)
MAIN_KEYS = (
    ("run_dir", "output folder of the run (config, datasets, checkpoints, figures, report.md)"),
    ("seed", "seed of the collection (terrains, starts, goals, lidar noise)"),
    (
        "train_chunks",
        "collection chunks for the training set (each num_envs x replans_per_chunk s)",
    ),
    ("test_chunks", "collection chunks for the test set, on test_terrain"),
    ("test_terrain", "held-out terrain distribution of the test set (terrains/*.json)"),
    ("models", "classifiers to train: cnn, cnn_counts, one_conv, mlp, linear, rescnn"),
    ("collect.num_envs", "robots simulated at once"),
    ("collect.terrain", "training terrain distribution (terrains/*.json)"),
    ("collect.replans_per_chunk", "replan periods (1 s each) per collection chunk"),
    ("lidar.pitch_deg", "lidar spin axis tilted forward by this many degrees"),
    ("memory.policy", "point memory: ring (newest points) or voxel (one point per voxel)"),
    (
        "edges.frame",
        "edge height-field frame: edge (turned to the edge's heading) or world (the paper's)",
    ),
    ("graph.num_nodes", "nodes of the Halton planning graph"),
    ("train.epochs", "classifier training epochs (early stopping on the validation loss)"),
    ("train.seeds", "training seeds per classifier (mean and spread reported)"),
    (
        "spec.encoding",
        "classifier input: masked (observed-cell mask, unseen at the median) or paper",
    ),
    ("train.label", "positives: failure (fell or stuck) or fall (falls only)"),
    ("video.enabled", "render the rollout GIF (MuJoCo offscreen, needs EGL or OSMesa)"),
)


def help_text() -> str:
  """The ``--help`` text: what the job does, its presets, its main keys and an example."""
  from superedge_jax.pipeline import presets

  base = presets.get_config("cpu_demo")
  lines = [
      f"usage: {PROG} [--config=FILE[:PRESET]] [--config.KEY=VALUE ...]",
      "",
      "Runs the SuperEdge study end to end into one run folder: batched MJX rollouts of the",
      "ANYmal C with the shipped locomotion policy collect labelled edge height fields (train",
      "and held-out test terrains), trains the edge classifiers at several seeds beside strong",
      "baselines (height variance, look-ahead prior, gradient-boosted trees), evaluates them",
      "(AUC/AP with 95% intervals by test rollout, by look-ahead and by distance), renders a",
      "rollout GIF and writes report.md. A re-run with the same run_dir resumes.",
      "",
      "presets (--config=experiments/configs/pipeline.py:PRESET; default cpu_demo):",
  ]
  for name, what in presets.PRESET_HELP.items():
    lines.append(f"  {name:10s} {what}")
  lines += [
      "",
      "main config keys (cpu_demo default in brackets; every key: --config.<section>.<key>):",
  ]
  for key, what in MAIN_KEYS:
    lines.append(f"  {key:28s} {what} [{_lookup(base, key)}]")
  lines += [
      "",
      f"config sections: {', '.join(k for k, v in base.items() if hasattr(v, 'items'))}",
      "",
      "example:",
      f"  {PROG} --config=experiments/configs/pipeline.py:gpu --config.collect.num_envs=2048 "
      "--config.models=cnn,cnn_counts --config.run_dir=runs/gpu2048",
      "",
  ]
  return "\n".join(lines)


def _lookup(cfg, dotted: str):
  for part in dotted.split("."):
    cfg = cfg[part]
  return cfg


def unknown_key(cfg, dotted: str):
  """``None`` if ``dotted`` names a key of ``cfg``, else a one-line error naming the first
  unknown part and the keys allowed there."""
  node, path = cfg, []
  for part in dotted.split("."):
    keys = list(node.keys()) if hasattr(node, "keys") else []
    if part not in keys:
      where = "config" + "".join(f".{p}" for p in path)
      return (
          f"unknown config key {'.'.join(path + [part])!r}: {where} has keys "
          f"{', '.join(sorted(keys)) if keys else '(none: it is a value)'}"
      )
    node, path = node[part], path + [part]
  return None


def load_config(spec: str):
  """The ConfigDict of ``FILE[:PRESET]`` (the file's ``get_config(preset)``), as
  ``--config`` loads it."""
  import importlib.util

  path, _, preset = spec.partition(":")
  if not os.path.isfile(path):
    raise OSError(f"no config file {path!r}")
  mod_spec = importlib.util.spec_from_file_location("_superedge_config", path)
  mod = importlib.util.module_from_spec(mod_spec)
  mod_spec.loader.exec_module(mod)
  return mod.get_config(preset) if preset else mod.get_config()


def override_error(args, default):
  """The one-line error of a command line's ``--config`` flags, or None: ``default`` is the
  flag's ``FILE[:PRESET]`` (``--config=`` picks another; the last one counts, as for absl) or
  a ConfigDict; a config file that does not load, or a ``--config.<key>`` override of a key
  the config does not have, is named."""
  base = default
  if isinstance(default, str):
    specs = [a.split("=", 1)[1] for a in args if a.startswith("--config=")]
    spec = specs[-1] if specs else default
    try:
      base = load_config(spec)
    except (OSError, ValueError, AttributeError, ImportError) as e:
      return f"--config={spec}: {e}"
  for a in args:
    if a.startswith("--config."):
      key, eq, value = a[len("--config.") :].partition("=")
      msg = unknown_key(base, key) or (bad_value(base, key, value) if eq else None)
      if msg:
        return msg
  return None


def bad_value(cfg, dotted: str, value: str):
  """``None`` if ``value`` reads as the type of key ``dotted``'s value, else a one-line error
  naming the key, what it takes and what was given."""
  old = _lookup(cfg, dotted)
  kinds = (
      (bool, "true or false", lambda v: v.lower() in ("true", "false", "1", "0")),
      (int, "an integer", lambda v: v.lstrip("+-").isdigit()),
      (float, "a number", lambda v: _is_float(v)),
  )
  for kind, what, ok in kinds:
    if type(old) is kind:
      return None if ok(value) else f"config.{dotted} takes {what}, got {value!r}"
  return None


def _is_float(v: str) -> bool:
  try:
    float(v)
    return True
  except ValueError:
    return False


def config_first(args):
  """``args`` with every ``--config=FILE[:PRESET]`` moved before the ``--config.<key>``
  overrides, so that either order works as a user types them."""
  first = [a for a in args if a.startswith("--config=")]
  return first + [a for a in args if not a.startswith("--config=")]


def _fail(message: str) -> int:
  from superedge_jax.core.errors import USAGE_EXIT

  print(f"{PROG}: error: {message}", file=sys.stderr)
  return USAGE_EXIT


def main(argv=None) -> int:
  argv = list(sys.argv if argv is None else argv)
  args = argv[1:]
  if any(a in ("-h", "--help", "-help", "--helpshort", "--helpfull") for a in args):
    print(help_text())
    return 0
  import superedge_jax  # noqa: F401  (imports MuJoCo without its optional-backend notices)
  from absl import flags, logging
  from ml_collections import config_flags

  from superedge_jax.pipeline import presets

  msg = override_error(
      args, f"{presets.__file__}:cpu_demo"
  )  # before the flag: defining it parses argv
  if msg:
    return _fail(msg)
  argv = argv[:1] + config_first(args)
  sys.argv = argv  # defining the flag reads sys.argv, where --config=FILE must come first
  if "config" not in flags.FLAGS:
    config_flags.DEFINE_config_file(
        "config", f"{presets.__file__}:cpu_demo", "pipeline preset file[:preset]", lock_config=True
    )
  try:
    flags.FLAGS(argv)
  except flags.Error as e:
    return _fail(str(e).strip().splitlines()[0])
  cfg = flags.FLAGS.config
  logging.set_verbosity(logging.WARNING)
  from superedge_jax.pipeline import study
  from superedge_jax.pipeline.cache import enable_compile_cache

  from superedge_jax.core.errors import INPUT_ERRORS

  try:
    study.validate(cfg)
    enable_compile_cache(cfg.compile_cache)
    study.run_study(cfg)
  except (study.StudyError, *INPUT_ERRORS) as e:
    return _fail(" ".join(str(e).split()))
  return 0


def entry() -> None:
  """The ``superedge`` console script."""
  sys.exit(main())


if __name__ == "__main__":
  entry()
