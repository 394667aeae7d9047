"""Classifiers shipped with the package (``superedge_jax/assets/classifiers/<name>/``): each a
checkpoint of :func:`superedge_jax.classifier.checkpoints.save_classifier` with the main job's
``config.json`` of the run that trained it beside it as ``run_config.json`` (its collection
settings: the edge frame, grid, sensors and memory its inputs were made with). Its card, with
the command that trained it, its data and its test figures, is in docs/results.md.

``resolve(path_or_name)`` turns a name into its folder, so that ``load_classifier("rescnn_gpu")``
and ``experiments.navigate --config.classifier=rescnn_gpu`` load it; ``DEFAULT`` is the one
navigation uses when no classifier is given.
"""

from __future__ import annotations

import json
from pathlib import Path

from superedge_jax.rollout import config as rollout_config

SHIPPED_DIR = Path(__file__).resolve().parents[1] / "assets" / "classifiers"
DEFAULT = "rescnn_gpu"  # the shipped classifier navigation uses when none is given
RUN_CONFIG = "run_config.json"  # the training run's config.json, beside a shipped checkpoint


def names() -> list:
  """The shipped classifiers' names, sorted."""
  if not SHIPPED_DIR.is_dir():
    return []
  return sorted(p.name for p in SHIPPED_DIR.iterdir() if (p / "classifier.json").is_file())


def resolve(path_or_name) -> Path:
  """A checkpoint folder: ``path_or_name`` itself where it exists or is a path (with a folder
  in it: its loader names the missing file), else the shipped classifier of that name; a
  FileNotFoundError naming it and the shipped names for a bare name that is neither."""
  p = Path(path_or_name)
  if p.exists() or p.name != str(path_or_name):
    return p
  if (SHIPPED_DIR / p.name / "classifier.json").is_file():
    return SHIPPED_DIR / p.name
  raise FileNotFoundError(
      f"classifier {str(path_or_name)!r}: no such checkpoint folder, and no shipped classifier of "
      f"that name (shipped: {names() or 'none'})"
  )


def run_config(checkpoint) -> Path | None:
  """The training run's config.json shipped beside ``checkpoint`` (None where there is none)."""
  f = Path(checkpoint) / RUN_CONFIG
  return f if f.is_file() else None


def collection_of(checkpoint):
  """The collection settings a checkpoint records (``classifier.json``'s ``extra.collection``,
  written by the classifier study) as a ``CollectConfig``, or None for one saved without them."""
  f = resolve(checkpoint) / "classifier.json"
  if not f.is_file():
    return None
  sec = json.loads(f.read_text()).get("extra", {}).get("collection")
  return rollout_config.config_from_dict(sec) if sec else None
