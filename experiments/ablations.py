"""The paper's proposed studies as config switches of the main job: one run folder per variant,
then a table of test AUC / AP per model (and, with ``--nav_envs``, the navigation comparison
with each variant's CNN (``nav_model``) under that variant's own collection settings).

  python -m experiments.ablations --preset=gpu --root=runs/ablations --nav_envs=1024
  python -m experiments.ablations --preset=tiny --variants=base,no_counts --root=/tmp/abl   # CPU smoke
  python -m experiments.ablations --preset=gpu --variants=base,fall_labels --nav_envs=1024 \
    --nav_args="--terrain=nav_test --risk_weight=20"

Variants (``--variants``, comma-separated; ``base`` is the preset itself):
  voxel, small_memory, voxel_small_memory   point memory: voxel pruning / a quarter of the capacity
  large_memory                              four times the capacity (65,536 points)
  edge_frame                                edge-aligned patches instead of world-aligned
  no_counts                                 without the point-count channel (changes the models that
                                            read it, rescnn; the paper's models read heights only)
  counts_cnn                                the paper's CNN over heights and the point-count channel
                                            (model cnn_counts, from base's dataset) against base's cnn
  nodes_200, nodes_800                      graph resolution (the preset has 400 nodes)
  regression                                cost regression (MSE) of the failure cost instead of fall
                                            classification
  energy_regression, tracking_regression    regression of the energy per metre of edge / the mean
                                            speed-tracking error on it (both with the failure's cost
                                            left out); navigation reads a regression's predicted cost
                                            through navigate's --cost_offset / --cost_scale defaults
  fall_labels                               trained and tested on fall-only labels (a stuck
                                            rollout's edges negative), from the same dataset
  blame_labels                              trained and tested on blame labels (rollout.blame: each
                                            failure once, on the edge of the plan that led there)
  privileged                                the same models trained and tested on the terrain's own
                                            heights over each edge (every cell known): the ceiling
                                            that the observation sets, on the same edges and labels
  with_pits                                 collected on ``train_pits``: the training terrains plus
                                            trenches and pits of other sizes than the test sets'
  lidar_pitch20                             the lidar tilted forward by 20 deg (sees the ground from
                                            0.6 m ahead of the base instead of 2.3 m, and less far)
  pits_pitch20                              both: collected on ``train_pits`` with the lidar tilted 20 deg
Variants combine with ``+`` (``pits_pitch20+voxel+edge_frame``: every part's switches; two parts
that set one key to different values are an error). Variants that change only training (no_counts,
counts_cnn, the regressions, fall_labels, privileged) reuse ``base``'s dataset (a symbolic link), and a combination reuses
the dataset of its other parts (``voxel+no_counts`` trains on ``voxel``'s), so that variant runs
first whenever one of them is asked for. Every variant's
folder resumes like the main job (finished chunks are kept), and a finished variant is not
re-run; asked for more models (``--set models=...``) it trains only the new ones; any other change
to a finished variant's settings is an error naming it. Navigation writes
``<variant>/nav_<model>.json`` (resume folder ``nav_<model>/``); the naive planner's results are
shared between a variant's models. Writes ``<root>/ablations.json`` and ``<root>/ablations.md``.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from experiments.common import write_json

# the regressions' target scales (train.py learns target / spec.cost_scale): about a typical
# edge's value, so that the normalised targets are of order 1
ENERGY_SCALE, TRACKING_SCALE = 300.0, 0.2
VARIANTS = {
    "base": {},
    "voxel": {"memory.policy": "voxel"},
    "small_memory": {"memory.capacity": 4096},
    "voxel_small_memory": {"memory.policy": "voxel", "memory.capacity": 4096},
    "large_memory": {"memory.capacity": 65536},
    "edge_frame": {"edges.frame": "edge"},
    "no_counts": {"spec.use_counts": False},
    "counts_cnn": {"models": "cnn_counts"},
    "nodes_200": {"graph.num_nodes": 200},
    "nodes_800": {"graph.num_nodes": 800},
    "regression": {"train.loss": "mse"},
    "energy_regression": {"train.loss": "mse", "train.target": "energy", "spec.cost_scale": ENERGY_SCALE},
    "tracking_regression": {"train.loss": "mse", "train.target": "tracking", "spec.cost_scale": TRACKING_SCALE},
    "fall_labels": {"train.label": "fall"},
    "privileged": {"train.heights": "true"},
    "blame_labels": {"train.label": "blame"},  # each failure once, on the edge of the plan that led there  # the same models on the terrain itself: the observation's ceiling
    "with_pits": {"collect.terrain": "train_pits"},
    "lidar_pitch20": {"lidar.pitch_deg": 20.0},
    "pits_pitch20": {"collect.terrain": "train_pits", "lidar.pitch_deg": 20.0},
}
TRAINING_ONLY = ("no_counts", "counts_cnn", "regression", "energy_regression", "tracking_regression", "fall_labels",
                 "privileged", "blame_labels")


def variant_config(preset: str, name: str, root: Path, overrides=()):
  """The main job's config for one variant: the preset, then ``overrides`` (``key=value``
  strings for every variant), then the variant's own switches."""
  from superedge_jax.pipeline import presets
  own = switches(name)
  c = presets.get_config(preset)
  c.run_dir = str(root / name)
  c.video.enabled = False
  for item in overrides:
    key, sep, value = item.partition("=")
    if not sep:
      raise ValueError(f"--set entries are key=value, got {item!r}")
    try:
      value = json.loads(value)  # numbers, true/false, lists; anything else stays a string
    except json.JSONDecodeError:
      pass
    _set(c, key, value)
  for key, value in own.items():
    _set(c, key, value)
  return c


def switches(name: str) -> dict:
  """A variant's config switches; ``a+b`` has the switches of both ``a`` and ``b``."""
  out, owner = {}, {}
  for part in name.split("+"):
    if part not in VARIANTS:
      where = f" in {name!r}" if part != name else ""
      raise ValueError(f"unknown ablation variant {part!r}{where}; known: {sorted(VARIANTS)} (combine with '+')")
    for key, value in VARIANTS[part].items():
      if key in out and out[key] != value:
        raise ValueError(f"ablation variant {name!r}: {owner[key]!r} sets {key}={out[key]!r} but {part!r} sets "
                         f"{key}={value!r}")
      out[key], owner[key] = value, part
  return out


def data_source(name: str) -> str:
  """The variant whose dataset ``name`` trains on: itself, or, where some of its parts change only
  training, the combination of its other parts (``base`` if none is left)."""
  parts = name.split("+")
  if not any(p in TRAINING_ONLY for p in parts):
    return name
  return "+".join(p for p in parts if p not in TRAINING_ONLY and p != "base") or "base"


def _set(c, dotted: str, value):
  *path, leaf = dotted.split(".")
  node = c
  for p in path:
    if p not in node:
      raise ValueError(f"unknown config key {dotted!r}")
    node = node[p]
  if leaf not in node:
    raise ValueError(f"unknown config key {dotted!r}")
  try:
    node[leaf] = value
  except TypeError as e:  # ml_collections keeps a field's type: --set video.enabled=False is a string
    raise ValueError(f"--set {dotted}={value!r}: the config holds {type(node[leaf]).__name__} "
                     f"{node[leaf]!r} there (values are JSON: true / false, numbers, quoted strings)") from e


def ordered(names):
  """The variants in run order: ``base`` first, and each variant whose dataset another one
  trains on before that one (added when not asked for)."""
  out = []
  for n in dict.fromkeys(names):
    src = data_source(n)
    if src != n and src not in out:
      out.append(src)
    if n not in out:
      out.append(n)
  return sorted(out, key=lambda n: n != "base")


def table(rows: dict) -> str:
  """AUC / AP per model (a regression's predicted cost ranks the failure labels), the CNN's
  fit to its own regression target where it has one (R^2 / Spearman), the navigation."""
  models = sorted({m for r in rows.values() for m in r["models"]})
  head = ("| variant | " + " | ".join(f"{m} AUC / AP" for m in models) + " | cnn regression R^2 / Spearman "
          "| navigation: success / fall |")
  lines = [head, "| --- |" + " ---: |" * (len(models) + 2)]
  num = lambda x: "-" if x is None else f"{x:.3f}"
  for name, r in rows.items():
    cells = [f"{r['models'][m]['auc']:.3f} / {r['models'][m]['ap']:.3f}" if m in r["models"] else "-" for m in models]
    reg = r["models"].get("cnn", {}).get("regression")
    reg_s = f"{num(reg['r2'])} / {num(reg['spearman'])}" if reg else "-"
    nav = r.get("navigation")
    nav_s = f"{nav['success_rate']:.2f} / {nav['fall_rate']:.2f}" if nav else "-"
    lines.append(f"| {name} | " + " | ".join(cells) + f" | {reg_s} | {nav_s} |")
  return "\n".join(lines) + "\n"


def to_run(name: str, c, run: Path):
  """The config to run variant ``name`` under, or None where ``run`` holds its finished results
  under the same config. A finished run asked for models it has not trained runs again with
  its models and the new ones (the trained ones are kept, the new ones trained); any other
  change is an error naming it."""
  if not (run / "metrics.json").exists():
    return c
  from superedge_jax.pipeline import study
  from superedge_jax.classifier.study import models_of
  import ml_collections
  old = json.loads((run / "config.json").read_text())
  changes = study.config_changes(old, c)
  if not changes:
    return None
  if {k for k, _, _ in changes} != {"models"}:
    said = "; ".join(f"{k}: {o!r} there, {v!r} now" for k, o, v in changes if k != "models")
    raise ValueError(f"ablation {name!r}: {run} finished under other settings ({said}); use another --root, or "
                     f"delete {run / 'metrics.json'} to run it again under these")
  have = models_of(ml_collections.ConfigDict(old))
  new = [m for m in models_of(c) if m not in have]
  if not new:  # the models asked for are among those trained
    return None
  todo = ml_collections.ConfigDict(c.to_dict())
  todo.models = ",".join(have + new)
  return todo


def nav_model(c) -> str:
  """The model a variant navigates with: its ``cnn``, or its first model when it trains no
  ``cnn`` (``counts_cnn`` trains ``cnn_counts`` only)."""
  from superedge_jax.classifier.study import models_of
  models = models_of(c)
  return "cnn" if "cnn" in models else models[0]


def main(argv=None):
  ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  ap.add_argument("--preset", default="cpu_demo")
  ap.add_argument("--variants", default=",".join(VARIANTS))
  ap.add_argument("--root", default="runs/ablations")
  ap.add_argument("--set", action="append", default=[], help="key=value for every variant, e.g. collect.num_envs=2048")
  ap.add_argument("--nav_envs", type=int, default=0, help="navigation envs per variant (0: no navigation)")
  ap.add_argument("--nav_replans", type=int, default=60)
  ap.add_argument("--nav_args", default="", help="more navigate flags for every variant, space-separated, e.g. "
                                                 "'--terrain=nav_test --risk_weight=20' (one weight, one threshold)")
  a = ap.parse_args(argv)
  nav_args = a.nav_args.split()
  if any(x.startswith(("--risk_weight=", "--block_threshold=")) and "," in x for x in nav_args):
    raise SystemExit(f"--nav_args takes one --risk_weight and one --block_threshold per run, got {a.nav_args!r}")
  root = Path(a.root)
  names = ordered([v.strip() for v in a.variants.split(",") if v.strip()])
  configs = {n: variant_config(a.preset, n, root, a.set) for n in names}  # every config checked before any run
  from superedge_jax.pipeline import study
  from superedge_jax.pipeline.cache import enable_compile_cache
  for c in configs.values():
    study.validate(c)
  enable_compile_cache(configs[names[0]].compile_cache)
  rows = {}
  for n in names:
    c = configs[n]
    run, src, own = Path(c.run_dir), data_source(n), switches(n)
    if src != n and not (run / "dataset").exists():
      run.mkdir(parents=True, exist_ok=True)
      (run / "dataset").symlink_to((root / src / "dataset").resolve(), target_is_directory=True)
    todo = to_run(n, c, run)
    if todo is not None:
      print(f"== ablation {n}: {own or 'the preset'} (models {todo.models})", flush=True)
      study.run_study(todo)
    metrics = json.loads((run / "metrics.json").read_text())
    study_name = "all" if "all" in metrics["studies"] else next(iter(metrics["studies"]))
    st = metrics["studies"][study_name]
    r = {"switches": own, "models": {m: {k: v[k] for k in ("auc", "ap", "regression") if k in v}
                                             for m, v in st["models"].items()}}
    if a.nav_envs > 0:  # a regression's cost is read through navigate's cost_offset / cost_scale defaults
      from experiments import navigate
      model = nav_model(c)
      out, resume = run / f"nav_{model}.json", run / f"nav_{model}"
      args = [f"--classifier={run / 'studies' / study_name / 'checkpoints' / model}", f"--envs={a.nav_envs}",
              f"--replans={a.nav_replans}", f"--config_from={run}", f"--out={out}", f"--resume_dir={resume}",
              f"--policy={c.policy}", *nav_args]
      if not navigate.written_with(out, args):
        print(f"== navigation {n} with its {model}", flush=True)  # the naive planner's results are shared
        others = [f"--naive_from={d}" for d in sorted(run.glob("nav_*")) if d.is_dir() and d != resume]
        navigate.main(args + others)
      nav = json.loads(out.read_text())["results"]
      r["nav_model"] = model
      r["navigation"] = nav["superedge"]
      r["navigation_naive"] = nav["naive"]
    rows[n] = r
    write_json(root / "ablations.json", {"preset": a.preset, "set": a.set, "variants": rows})
    (root / "ablations.md").write_text(table(rows))
  print(table(rows))


if __name__ == "__main__":
  main()
