"""The paper's proposed studies as config switches of the main job (``experiments/ablations.py``
lists the variants): one run folder per variant, a table of test AUC / AP per model, and with
navigation settings the naive planner against SuperEdge with each variant's CNN under that
variant's own collection settings.
"""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from superedge_jax.data.dataset import write_json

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
    "privileged": {"train.heights": "true"},  # the same models on the terrain itself: the observation's ceiling
    "blame_labels": {"train.label": "blame"},  # each failure once, on the edge of the plan that led there
    # the sensors (perception.cameras): the four depth cameras alone, or with the lidar, into one
    # memory; the naive planner walks the same rollouts whatever the sensors see
    "cameras": {"collect.sensors": "cameras"},
    "lidar_cameras": {"collect.sensors": "both"},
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


def _navigate(n, c, run: Path, study_name: str, nav: dict, log) -> dict:
  """Variant ``n``'s navigation with its ``nav_model`` (``nav``: NavigationConfig settings, one
  risk weight and one threshold), written to ``<run>/nav_<model>.json`` and reused from there
  when written under the same settings; the naive planner's results are shared between a
  variant's models. A regression's cost is read through the checkpoint's target quantiles."""
  from superedge_jax.navigation import study as NAV
  from superedge_jax.sim.locomotion import policy_by_name
  model = nav_model(c)
  out, resume = run / f"nav_{model}.json", run / f"nav_{model}"
  others = tuple(str(d) for d in sorted(run.glob("nav_*")) if d.is_dir() and d != resume)
  cfg = NAV.NavigationConfig(**{"policy": c.policy, **nav}, classifier=str(run / "studies" / study_name / "checkpoints" / model),
                             config_from=str(run), resume_dir=str(resume), naive_from=others)
  key = json.loads(json.dumps({k: v for k, v in dataclasses.asdict(cfg).items() if k != "naive_from"}))
  if not (out.exists() and json.loads(out.read_text()).get("config") == key):
    log(f"== navigation {n} with its {model}")
    rows = NAV.navigate(cfg, policy_by_name(cfg.policy), log=log)
    write_json(out, {"config": key, "results": rows})
  res = json.loads(out.read_text())["results"]
  superedge = next(k for k in res if k != "naive")  # the one SuperEdge planner (its name tells its hysteresis)
  return {"nav_model": model, "navigation": res[superedge], "navigation_naive": res["naive"]}


# the navigation settings every variant shares (``--nav_args``; the rest are each variant's own),
# with the type of their config value
NAV_KEYS = {"terrain": str, "risk_weight": str, "block_threshold": str, "hysteresis": str, "unobserved_p": float,
            "cost_offset": float, "cost_scale": float, "seed": int, "env_chunks": int}


def nav_settings(items, envs: int, replans: int) -> dict:
  """The NavigationConfig settings of every variant's navigation from ``key=value`` items of
  ``experiments/configs/navigate.py`` (written ``--key=value`` or ``--config.key=value`` alike;
  one risk weight, threshold and hysteresis); one ValueError naming what is not allowed."""
  from superedge_jax.navigation import study as NAV
  c = NAV.get_config()
  c.classifier, c.envs, c.replans = "each variant's", int(envs), int(replans)
  for item in items:
    k, sep, v = item.lstrip("-").removeprefix("config.").partition("=")
    if not sep or k not in NAV_KEYS:
      raise ValueError(f"--nav_args: {item!r} is not key=value with key one of {sorted(NAV_KEYS)} (the ablations "
                       f"set the others per variant)")
    try:
      c[k] = NAV_KEYS[k](v)
    except ValueError:
      raise ValueError(f"--nav_args: {item!r}: {k} must be a {NAV_KEYS[k].__name__}") from None
  cfg = NAV.config_from_dict(c)
  if max(len(cfg.risk_weights), len(cfg.block_thresholds), len(cfg.hystereses)) > 1:
    raise ValueError(f"--nav_args takes one risk_weight, block_threshold and hysteresis per run, got {list(items)}")
  keep = ("terrain", "risk_weights", "block_thresholds", "hystereses", "unobserved_p", "cost_offset", "cost_scale",
          "seed", "env_chunks", "envs", "replans")
  return {k: v for k, v in dataclasses.asdict(cfg).items() if k in keep}


def run_ablations(preset: str, root, variants, sets=(), nav: dict | None = None, log=print) -> dict:
  """Every asked variant (and the ones whose datasets they train on) run, resumed or reused;
  ``<root>/ablations.json`` and ``ablations.md`` written after each. ``nav``: navigation
  settings (NavigationConfig fields; None: no navigation)."""
  from superedge_jax.pipeline import study
  from superedge_jax.pipeline.cache import enable_compile_cache
  if nav is not None and (len(nav.get("risk_weights", (0,))) != 1 or len(nav.get("block_thresholds", (0,))) != 1):
    raise ValueError(f"navigation takes one risk weight and one block threshold per variant, got {nav}")
  root = Path(root)
  names = ordered(variants)
  configs = {n: variant_config(preset, n, root, sets) for n in names}  # every config checked before any run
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
      log(f"== ablation {n}: {own or 'the preset'} (models {todo.models})")
      study.run_study(todo)
    metrics = json.loads((run / "metrics.json").read_text())
    study_name = "all" if "all" in metrics["studies"] else next(iter(metrics["studies"]))
    st = metrics["studies"][study_name]
    rows[n] = {"switches": own, "models": {m: {k: v[k] for k in ("auc", "ap", "regression") if k in v}
                                           for m, v in st["models"].items()}}
    if nav is not None:
      rows[n].update(_navigate(n, c, run, study_name, nav, log))
    write_json(root / "ablations.json", {"preset": preset, "set": list(sets), "variants": rows})
    (root / "ablations.md").write_text(table(rows))
  return rows
