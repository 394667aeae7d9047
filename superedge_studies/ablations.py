"""The paper's proposed studies as config switches of the main job (``experiments/ablations.py``
lists the variants): one run folder per variant, a table of test AUC / AP per model, and with
navigation settings the naive planner against SuperEdge with each variant's CNN under that
variant's own collection settings.

In: a config (:func:`get_config`; ``experiments/configs/ablations.py:<preset>``): the
variants, the root folder, ``pipeline`` (the main job's config of the preset, which every
variant starts from) and ``nav`` (``experiments/configs/navigate.py``'s keys; ``nav.envs`` 0:
no navigation). Out, in ``root``: one main-job run folder per variant, ``ablations.json`` and
``ablations.md``.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import ml_collections

from superedge_jax.classifier.study import models_of
from superedge_jax.core.files import write_json
from superedge_jax.navigation import study as navigation_study
from superedge_jax.pipeline import presets, study
from superedge_jax.pipeline.cache import enable_compile_cache
from superedge_jax.sim.locomotion import policy_by_name

# the regressions' target scales (train.py learns target / spec.cost_scale): about a typical
# edge's value, so that the normalised targets are of order 1
ENERGY_SCALE, TRACKING_SCALE = 300.0, 0.2
VARIANTS = {
    "base": {},
    "voxel": {"memory.policy": "voxel"},
    "small_memory": {"memory.capacity": 4096},
    "voxel_small_memory": {"memory.policy": "voxel", "memory.capacity": 4096},
    "large_memory": {"memory.capacity": 65536},
    "edge_frame": {"edges.frame": "edge"},  # the default: as base
    # the paper's world-aligned patches, augmented with the square's symmetries (their heading is not an input)
    "world_frame": {"edges.frame": "world", "train.augment": "dihedral"},
    # the paper's input: heights against the base, unseen cells at the base's height, no mask, no augmentation
    "paper_input": {
        "spec.encoding": "paper",
        "spec.stats": False,
        "train.augment": "none",
        "train.dropout": 0.0,
    },
    "no_counts": {"spec.use_counts": False},
    "counts_cnn": {"models": "cnn_counts"},
    "nodes_200": {"graph.num_nodes": 200},
    "nodes_800": {"graph.num_nodes": 800},
    "regression": {"train.loss": "mse"},
    "energy_regression": {
        "train.loss": "mse",
        "train.target": "energy",
        "spec.cost_scale": ENERGY_SCALE,
    },
    "tracking_regression": {
        "train.loss": "mse",
        "train.target": "tracking",
        "spec.cost_scale": TRACKING_SCALE,
    },
    "fall_labels": {"train.label": "fall"},
    "privileged": {
        "train.heights": "true"
    },  # the same models on the terrain itself: the observation's ceiling
    "blame_labels": {
        "train.label": "blame"
    },  # each failure once, on the edge of the plan that led there
    # the sensors (perception.cameras): the lidar alone, the four depth cameras alone, or both
    # into one memory (the default); the naive planner walks the same rollouts whatever they see
    "lidar_only": {"collect.sensors": "lidar"},
    "cameras": {"collect.sensors": "cameras"},
    "lidar_cameras": {"collect.sensors": "both"},
    "with_pits": {"collect.terrain": "train_pits"},
    "lidar_pitch20": {"lidar.pitch_deg": 20.0},
    "pits_pitch20": {"collect.terrain": "train_pits", "lidar.pitch_deg": 20.0},
}
TRAINING_ONLY = (
    "paper_input",
    "no_counts",
    "counts_cnn",
    "regression",
    "energy_regression",
    "tracking_regression",
    "fall_labels",
    "privileged",
    "blame_labels",
)


# the keys of navigate's config that are each variant's own (set here: config.nav has none of them)
OWN_NAV_KEYS = (
    "classifier",
    "config_from",
    "resume_dir",
    "naive_from",
    "examples_dir",
    "out",
    "policy",
)


def get_config(preset: str = "cpu_demo") -> ml_collections.ConfigDict:
  """The ablations' config on the main job's ``preset`` (``presets.PRESETS``): every variant
  (``variants``, a comma list; combine parts with '+'), ``root``, ``pipeline`` (the preset's
  main-job config, video off: keys set here hold for every variant, e.g.
  ``--config.pipeline.collect.num_envs=2048``) and ``nav`` (navigation of each variant with its
  CNN: navigate's keys, ``nav.envs`` 0 for none; the variant's classifier, collection settings
  and resume folders are its own)."""
  c = ml_collections.ConfigDict()
  c.preset = preset or "cpu_demo"
  c.variants = ",".join(VARIANTS)
  c.root = "runs/ablations"
  c.pipeline = presets.get_config(c.preset)
  c.pipeline.video.enabled = False
  c.nav = navigation_study.section(drop=OWN_NAV_KEYS, envs=0, replans=60)
  return c


def variant_config(base, name: str, root: Path):
  """The main job's config for one variant: ``base`` (a main-job config, or a preset's name),
  then the variant's own switches, in ``<root>/<name>``."""
  own = switches(name)
  if isinstance(base, str):
    c = presets.get_config(base)
    c.video.enabled = False
  else:
    c = ml_collections.ConfigDict(base.to_dict())
  c.run_dir = str(Path(root) / name)
  for key, value in own.items():
    presets.set_key(c, key, value)
  return c


def switches(name: str) -> dict:
  """A variant's config switches; ``a+b`` has the switches of both ``a`` and ``b``."""
  out, owner = {}, {}
  for part in name.split("+"):
    if part not in VARIANTS:
      where = f" in {name!r}" if part != name else ""
      raise ValueError(
          f"unknown ablation variant {part!r}{where}; known: {sorted(VARIANTS)} (combine with '+')"
      )
    for key, value in VARIANTS[part].items():
      if key in out and out[key] != value:
        raise ValueError(
            f"ablation variant {name!r}: {owner[key]!r} sets {key}={out[key]!r} but {part!r} sets "
            f"{key}={value!r}"
        )
      out[key], owner[key] = value, part
  return out


def data_source(name: str) -> str:
  """The variant whose dataset ``name`` trains on: itself, or, where some of its parts change only
  training, the combination of its other parts (``base`` if none is left)."""
  parts = name.split("+")
  if not any(p in TRAINING_ONLY for p in parts):
    return name
  return "+".join(p for p in parts if p not in TRAINING_ONLY and p != "base") or "base"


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
  head = (
      "| variant | "
      + " | ".join(f"{m} AUC / AP" for m in models)
      + " | cnn regression R^2 / Spearman "
      "| navigation: success / fall |"
  )
  lines = [head, "| --- |" + " ---: |" * (len(models) + 2)]
  num = lambda x: "-" if x is None else f"{x:.3f}"
  for name, r in rows.items():
    cells = [
        f"{r['models'][m]['auc']:.3f} / {r['models'][m]['ap']:.3f}" if m in r["models"] else "-"
        for m in models
    ]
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
  old = json.loads((run / "config.json").read_text())
  changes = study.config_changes(old, c)
  if not changes:
    return None
  if {k for k, _, _ in changes} != {"models"}:
    said = "; ".join(f"{k}: {o!r} there, {v!r} now" for k, o, v in changes if k != "models")
    raise ValueError(
        f"ablation {name!r}: {run} finished under other settings ({said}); use another --root, or "
        f"delete {run / 'metrics.json'} to run it again under these"
    )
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
  models = models_of(c)
  return "cnn" if "cnn" in models else models[0]


def _navigate(n, c, run: Path, study_name: str, nav: dict, log) -> dict:
  """Variant ``n``'s navigation with its ``nav_model`` (``nav``: NavigationConfig settings, one
  risk weight and one threshold), written to ``<run>/nav_<model>.json`` and reused from there
  when written under the same settings; the naive planner's results are shared between a
  variant's models. A regression's cost is read through the checkpoint's target quantiles."""
  model = nav_model(c)
  out, resume = run / f"nav_{model}.json", run / f"nav_{model}"
  others = tuple(str(d) for d in sorted(run.glob("nav_*")) if d.is_dir() and d != resume)
  cfg = navigation_study.config_from_dict(
      nav,
      "config.nav",
      policy=str(c.policy),
      classifier=str(run / "studies" / study_name / "checkpoints" / model),
      config_from=str(run),
      resume_dir=str(resume),
      naive_from=others,
  )
  key = json.loads(
      json.dumps({k: v for k, v in dataclasses.asdict(cfg).items() if k != "naive_from"})
  )
  if not (out.exists() and json.loads(out.read_text()).get("config") == key):
    log(f"== navigation {n} with its {model}")
    rows = navigation_study.navigate(cfg, policy_by_name(cfg.policy), log=log)
    write_json(out, {"config": key, "results": rows})
  res = json.loads(out.read_text())["results"]
  superedge = next(
      k for k in res if k != "naive"
  )  # the one SuperEdge planner (its name tells its hysteresis)
  return {"nav_model": model, "navigation": res[superedge], "navigation_naive": res["naive"]}


def nav_settings(nav):
  """``config.nav`` checked (None for ``nav.envs`` 0: no navigation); one ValueError naming the
  key for a bad value or a sweep (one risk weight, threshold and hysteresis per run)."""
  if int(nav.envs) == 0:
    return None
  if any("," in str(nav[k]) for k in navigation_study.SWEEPS):
    raise ValueError(
        f"config.nav takes one risk_weight, block_threshold and hysteresis per run, got "
        f"{nav.risk_weight!r}, {nav.block_threshold!r}, {nav.hysteresis!r}"
    )
  navigation_study.config_from_dict(nav, "config.nav", classifier="each variant's")
  return nav


def run_ablations(c, log=print) -> dict:
  """Every variant of config ``c`` (:func:`get_config`; and the ones whose datasets they train
  on) run, resumed or reused; ``<root>/ablations.json`` and ``ablations.md`` written after each."""
  nav = nav_settings(c.nav)
  root = Path(c.root)
  names = ordered([v.strip() for v in str(c.variants).split(",") if v.strip()])
  if not names:
    raise ValueError("config.variants names no variant; known: " + ", ".join(sorted(VARIANTS)))
  configs = {
      n: variant_config(c.pipeline, n, root) for n in names
  }  # every config checked before any run
  for vc in configs.values():
    study.validate(vc)
  changed = {
      k: v
      for k, _, v in study.config_changes(
          variant_config(c.preset, "base", root), variant_config(c.pipeline, "base", root)
      )
  }
  enable_compile_cache(configs[names[0]].compile_cache)
  rows = {}
  for n in names:
    vc = configs[n]
    run, src, own = Path(vc.run_dir), data_source(n), switches(n)
    if src != n and not (run / "dataset").exists():
      run.mkdir(parents=True, exist_ok=True)
      (run / "dataset").symlink_to((root / src / "dataset").resolve(), target_is_directory=True)
    todo = to_run(n, vc, run)
    if todo is not None:
      log(f"== ablation {n}: {own or 'the preset'} (models {todo.models})")
      study.run_study(todo)
    metrics = json.loads((run / "metrics.json").read_text())
    study_name = "all" if "all" in metrics["studies"] else next(iter(metrics["studies"]))
    st = metrics["studies"][study_name]
    rows[n] = {
        "switches": own,
        "models": {
            m: {k: v[k] for k in ("auc", "ap", "regression") if k in v}
            for m, v in st["models"].items()
        },
    }
    if nav is not None:
      rows[n].update(_navigate(n, vc, run, study_name, nav, log))
    write_json(root / "ablations.json", {"preset": c.preset, "set": changed, "variants": rows})
    (root / "ablations.md").write_text(table(rows))
  return rows
