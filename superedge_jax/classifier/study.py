"""Train every edge classifier and evaluate it on the held-out test set (library side of
``experiments/train_classifier.py`` and ``experiments/evaluate.py``).

``train_classifiers(config, workdir)`` writes ``checkpoints/<model>/`` and
``train_metrics.json``; ``evaluate_classifiers(config, workdir)`` reloads the checkpoints
and writes ``metrics.json`` and the figures. Notebooks call the same functions.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import jax
import ml_collections
import numpy as np

from superedge_jax.core.files import write_json, write_text
from superedge_jax.core import sections
from superedge_jax.data import dataset
from superedge_jax.classifier import baselines
from superedge_jax.classifier import evaluation
from superedge_jax.classifier import intervals
from superedge_jax.classifier import models
from superedge_jax.classifier import figures as plots
from superedge_jax.data import synthetic
from superedge_jax.classifier import checkpoints as classifier_checkpoints
from superedge_jax.classifier import encoding as classifier_encoding
from superedge_jax.classifier import train as classifier_train
from superedge_jax.rollout import config as rollout_config


def models_of(config):
  """The model names of ``config.models`` (comma-separated), each checked against ``models.MODELS``."""
  names = [m.strip() for m in str(config.models).split(",") if m.strip()]
  if not names:
    raise ValueError("config.models is empty: name at least one model")
  for m in names:
    if m not in models.MODELS:
      raise ValueError(f"config.models: unknown model {m!r}; known: {sorted(models.MODELS)}")
  return names


def collection_settings(config) -> dict:
  """``{"collection": {section: keys}}``: the collection settings the examples of ``config`` (a
  main-job config) were made under, saved in each checkpoint so that it alone says how to build
  its inputs (edge frame, grid, sensors, memory); {} for a config without them."""
  if "collect" not in config:
    return {}
  names = ("collect", *rollout_config.SECTIONS)
  return {
      "collection": {
          k: (config[k].to_dict() if hasattr(config[k], "to_dict") else dict(config[k]))
          for k in names
          if k in config
      }
  }


def validate_config(config):
  d = config.data
  if d.source not in ("synthetic", "dataset"):
    raise ValueError(f"config.data.source must be 'synthetic' or 'dataset', got {d.source!r}")
  if d.source == "synthetic":
    for k in ("n_train", "n_test", "grid"):
      if int(d[k]) < 1:
        raise ValueError(f"config.data.{k} must be >= 1, got {d[k]}")
    if int(d.grid) % 4:
      raise ValueError(f"config.data.grid must be a multiple of 4 (two 2x2 poolings), got {d.grid}")
  elif not d.train_path or not d.test_path:
    raise ValueError(
        "config.data.train_path and config.data.test_path are required for source='dataset'"
    )
  models_of(config)
  train_config(config, "cnn")
  seeds_of(config)
  baselines_of(config)
  label_of(config)
  target_of(config)
  heights_of(config)
  val_split_of(config)
  return config


# the study's training, where it differs from TrainConfig's defaults
STUDY_TRAINING = {"epochs": 30, "learning_rate": 2e-3, "patience": 8, "augment": "mirror"}
# the dataset keys of config.train and their defaults (label_of, target_of, heights_of, val_split_of)
DATA_KEYS = {
    "label": "failure",  # a positive: "failure" (fell or stuck in the corridor), "fall", "blame"
    "target": "cost",  # a regression's target: "cost", "energy" or "tracking"
    "heights": "observed",  # "observed" (binned from the point memory) or "true" (the terrain's)
    "val_split": "rollout",  # validation: whole rollouts, or "family" (held-out terrain families)
}
# the study's own keys of config.train: training seeds (seed, seed + 1, ...: every model and
# tree trained once per seed), the baselines scored beside the models, the bootstrap draws
STUDY_KEYS = {
    "seeds": 3,  # training seeds: seed, seed + 1, ...; every model and tree trained once per seed
    "baselines": "variance,lookahead,tree,tree_full",  # scored beside the models (baselines.py)
    "bootstrap": 1000,  # bootstrap draws of every interval (whole test rollouts resampled)
}
# TrainConfig's fields that config.train does not hold (the model and its kwargs are per model,
# spec a section of its own)
NOT_IN_TRAIN = ("model", "model_kwargs", "spec")


def training_sections() -> ml_collections.ConfigDict:
  """The ``train`` and ``spec`` config sections of the classifier study (the main job's and
  ``experiments/configs/classifier.py``'s, one source): :class:`TrainConfig`'s and
  :class:`InputSpec`'s fields at their defaults but :data:`STUDY_TRAINING`, the dataset keys
  :data:`DATA_KEYS` and the study's :data:`STUDY_KEYS`."""
  d = classifier_train.TrainConfig()
  c = ml_collections.ConfigDict()
  c.train = sections.to_section(d, NOT_IN_TRAIN, **STUDY_TRAINING, **DATA_KEYS, **STUDY_KEYS)
  c.spec = sections.to_section(d.spec)
  return c


def train_config(config, model: str, seed_index: int = 0) -> classifier_train.TrainConfig:
  """The TrainConfig of ``model`` from ``config.train`` / ``config.spec`` (every field read
  from its section by name, the section's value cast to the field's default's type), at the
  ``seed_index``-th training seed."""
  d = classifier_train.TrainConfig()
  casts = {  # a number given as another number type (a JSON int for a float field, say)
      f.name: type(getattr(d, f.name))
      for f in dataclasses.fields(d)
      if type(getattr(d, f.name)) in (int, float) and f.name != "pos_weight"
  }
  # a run config saved before a spec key existed reads it as it was trained (``saved_spec``)
  spec = sections.from_section(
      classifier_encoding.InputSpec, classifier_checkpoints.saved_spec(config.spec), "config.spec"
  )
  cfg = sections.from_section(
      classifier_train.TrainConfig,
      config.train,
      "config.train",
      parse=casts,
      ignore=(*DATA_KEYS, *STUDY_KEYS),
      model=model,
      spec=spec,
  )
  return dataclasses.replace(cfg, seed=cfg.seed + int(seed_index)).validate()


def seeds_of(config) -> int:
  n = int(config.train.get("seeds", STUDY_KEYS["seeds"]))
  if n < 1:
    raise ValueError(f"config.train.seeds must be >= 1 (training seeds per model), got {n}")
  return n


def baselines_of(config) -> list:
  """The baselines of ``config.train.baselines`` (comma-separated, see ``baselines.BASELINES``)."""
  names = [
      b.strip()
      for b in str(config.train.get("baselines", STUDY_KEYS["baselines"])).split(",")
      if b.strip()
  ]
  for b in names:
    if b not in baselines.BASELINES:
      raise ValueError(
          f"config.train.baselines: unknown baseline {b!r}; known: {baselines.BASELINES}"
      )
  return names


def checkpoint_dir(workdir, model: str, seed_index: int = 0) -> Path:
  """``checkpoints/<model>`` for the first training seed (the one a planner loads), and
  ``checkpoints/<model>_seed<k>`` for the k-th after it."""
  return Path(workdir) / "checkpoints" / (model if seed_index == 0 else f"{model}_seed{seed_index}")


def load_data(config):
  d = config.data
  if d.source == "synthetic":
    if (
        label_of(config) != "failure"
        or target_of(config) != "cost"
        or heights_of(config) != "observed"
    ):
      raise ValueError(
          f"config.train.label={label_of(config)!r} / target={target_of(config)!r} / "
          f"heights={heights_of(config)!r} need data.source='dataset' (the synthetic set has no "
          f"rollout outcomes, efforts or true heights)"
      )
    kw = dict(grid=int(d.grid), max_lookahead=int(d.max_lookahead))
    k_tr, k_te = jax.random.split(jax.random.key(int(d.seed)))
    return synthetic.make_synthetic(k_tr, int(d.n_train), **kw), synthetic.make_synthetic(
        k_te, int(d.n_test), **kw
    )
  label, target, heights = label_of(config), target_of(config), heights_of(config)
  return (
      dataset.load_labelled(d.train_path, label, target, heights),
      dataset.load_labelled(d.test_path, label, target, heights),
  )


def label_of(config) -> str:
  """``config.train.label`` (default "failure": fell or stuck in the edge's corridor, as
  collected; "fall": falls only; "blame": the failure blamed on one edge of the plan that led
  there, ``rollout.blame``)."""
  label = config.train.get("label", DATA_KEYS["label"])
  if label not in dataset.LABELS:
    raise ValueError(f"config.train.label must be one of {dataset.LABELS}, got {label!r}")
  return label


def heights_of(config) -> str:
  """``config.train.heights`` (default "observed": binned from the robot's point memory;
  "true": the terrain's own heights over the same cells, the privileged ceiling)."""
  heights = config.train.get("heights", DATA_KEYS["heights"])
  if heights not in dataset.HEIGHTS:
    raise ValueError(f"config.train.heights must be one of {dataset.HEIGHTS}, got {heights!r}")
  return heights


VAL_SPLITS = ("rollout", "family", "example")


def val_split_of(config) -> str:
  """``config.train.val_split``: "rollout" (default: every edge of a rollout on one side of
  the validation split, so early stopping never sees copies of a training failure),
  "family" (whole terrain families held out, as the test terrains are held out: a validation
  of the transfer to unseen terrain; rollouts stay whole, each walks one family) or
  "example" (a random share of the examples). Synthetic data have no rollouts: they are
  split by example either way."""
  v = config.train.get("val_split", DATA_KEYS["val_split"])
  if v not in VAL_SPLITS:
    raise ValueError(f"config.train.val_split must be one of {VAL_SPLITS}, got {v!r}")
  return v


def target_of(config) -> str:
  """``config.train.target``, what a regression (loss "mse") learns (default "cost": the
  failure cost as collected; "energy": J per metre of edge; "tracking": m/s)."""
  target = config.train.get("target", DATA_KEYS["target"])
  if target not in dataset.TARGETS:
    raise ValueError(f"config.train.target must be one of {dataset.TARGETS}, got {target!r}")
  if target != "cost" and config.train.loss != "mse":
    raise ValueError(
        f"config.train.target={target!r} is a regression target: it needs config.train.loss='mse', "
        f"got {config.train.loss!r}"
    )
  return target


def _split_groups_and_weights(config):
  """The training examples' validation-split groups (their rollouts or terrain families, for
  val_split 'rollout' or 'family') and loss weights (the label's, see
  ``dataset.example_weights``); None for synthetic data."""
  if config.data.source != "dataset":
    return None, None
  groups, split = None, val_split_of(config)
  if split != "example":
    try:
      groups = dataset.load_field(config.data.train_path, split)
    except ValueError as e:
      raise ValueError(
          f"config.train.val_split={split!r} needs the {split} of every example ({e}); "
          f"use config.train.val_split='example'"
      ) from None
  return groups, dataset.example_weights(config.data.train_path, label_of(config))


def _data_key(train) -> dict:
  """The training data's fingerprint: a model trained on the same data with the same config is
  kept on a re-run (an interrupted study resumes with the next model)."""
  return {
      "examples": int(len(train.label)),
      "positives": float(np.sum(train.label)),
      "height_sum": float(np.sum(np.asarray(train.heights), dtype=np.float64)),
  }


def train_classifiers(config, workdir, log=print) -> dict:
  """Trains every model of ``config.models`` at each of ``config.train.seeds`` seeds into
  :func:`checkpoint_dir`; writes ``train_metrics.json`` (per model: the first seed's record,
  with ``seeds`` holding every seed's)."""
  validate_config(config)
  workdir = Path(workdir)
  train, _ = load_data(config)
  grid = int(train.heights.shape[-1])
  out = {}
  data_key = _data_key(train)
  groups, weights = _split_groups_and_weights(config)
  for name in models_of(config):
    records = []
    for k in range(seeds_of(config)):
      cfg = train_config(config, name, k)
      ckpt = checkpoint_dir(workdir, name, k)
      done = ckpt.parent / f"{ckpt.name}.trained.json"
      key = {
          "config": classifier_checkpoints._config_dict(cfg),
          "data": data_key,
          "label": label_of(config),
          "target": target_of(config),
          "heights": heights_of(config),
          "val_split": val_split_of(config),
      }
      if done.exists() and ckpt.exists():
        prev = json.loads(done.read_text())
        if json.loads(json.dumps(key, default=str)) == prev["key"]:
          records.append(prev["result"])
          log(f"kept    {ckpt.name:9s} (trained before on the same data and config: {done})")
          continue
      res = classifier_train.fit(cfg, train, log=None, groups=groups, weights=weights)
      extra = collection_settings(config)
      if res.calibration is not None:
        extra["calibration"] = res.calibration
      if (
          cfg.loss == "mse"
      ):  # what a planner needs to read the predicted cost (navigate's cost_offset/scale)
        y = np.asarray(train.cost, np.float64)
        extra.update(
            target=target_of(config),
            target_quantiles={f"q{q}": float(np.quantile(y, q / 100)) for q in (10, 50, 90)},
        )
      classifier_checkpoints.save_classifier(ckpt, res.params, cfg, grid, extra)
      rec = {
          "seed": cfg.seed,
          "best_epoch": res.best_epoch,
          "examples_per_s": res.examples_per_s,
          "train_time_s": res.train_time_s,
          "num_params": res.num_params,
          "history": res.history,
          "calibration": res.calibration,
          "val_auc": res.val_auc,
          **peak_memory(),
      }
      records.append(rec)
      tmp = done.with_suffix(".tmp")
      tmp.write_text(json.dumps({"key": key, "result": rec}, default=str))
      tmp.replace(done)
      val = f" val_auc={res.val_auc:.3f}" if res.val_auc is not None else ""
      log(
          f"trained {ckpt.name:9s} params={res.num_params:8d} best_epoch={res.best_epoch:3d} "
          f"val_loss={res.history[res.best_epoch]['val_loss']:.4f}{val} throughput={res.examples_per_s:,.0f} ex/s"
      )
    out[name] = {
        **records[0],
        "seeds": records,
        "val_auc_seeds": intervals.seed_summary([r.get("val_auc") for r in records]),
    }
  write_json(workdir / "train_metrics.json", out)
  write_training_curves(out, workdir)
  return out


def peak_memory() -> dict:
  """The process's peak resident host memory so far and the default device's peak allocation
  (None where the backend keeps no count, as a CPU), in MiB: what holding the data and training
  took."""
  import resource
  import sys

  rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux, bytes on macOS
  stats = jax.devices()[0].memory_stats() or {}
  peak = stats.get("peak_bytes_in_use")
  return {
      "peak_host_mib": rss / (1 << 20) if sys.platform == "darwin" else rss / 1024,
      "peak_device_mib": None if peak is None else peak / (1 << 20),
  }


def write_training_curves(trained: dict, workdir) -> Path:
  """Every model's and seed's per-epoch losses as ``training_curves.csv`` (model, seed, epoch,
  train_loss, val_loss, best) and ``figures/training_curves.png``; the CSV's path."""
  import csv
  import io

  workdir = Path(workdir)
  rows = [
      {
          **{k: h[k] for k in ("epoch", "train_loss", "val_loss")},
          "model": name,
          "seed": r["seed"],
          "best": int(h["epoch"] == r["best_epoch"]),
      }
      for name, v in trained.items()
      for r in v["seeds"]
      for h in r["history"]
  ]
  f = workdir / "training_curves.csv"
  text = io.StringIO()
  w = csv.DictWriter(text, ["model", "seed", "epoch", "train_loss", "val_loss", "best"])
  w.writeheader()
  w.writerows(rows)
  write_text(f, text.getvalue())
  (workdir / "figures").mkdir(parents=True, exist_ok=True)
  plots.training_curves(rows, workdir / "figures" / "training_curves.png")
  return f


def _test_groups(config, n: int) -> np.ndarray:
  """The test edges' bootstrap groups: their rollouts (a dataset), else each edge its own."""
  if config.data.source == "dataset":
    try:
      return dataset.load_field(config.data.test_path, "rollout")
    except ValueError:
      pass
  return np.arange(n)


def _spread(labels, per_seed, groups, n_boot: int) -> dict:
  """The first seed's scores' bootstrap interval by ``groups`` and the AUC / AP over every
  seed's scores (``per_seed``, first seed first)."""
  aucs_aps = [evaluation.overall_auc_ap(labels, p) for p in per_seed]
  return {
      "intervals": intervals.grouped_bootstrap(labels, per_seed[0], groups, n_boot),
      "seeds": {m: intervals.seed_summary([a[m] for a in aucs_aps]) for m in ("auc", "ap")},
  }


def _score_models(config, workdir, train, test, groups) -> tuple:
  """(scores, results) of every trained model: the first seed's scores and grouped metrics,
  with the bootstrap interval and the spread over seeds."""
  scores, results = {}, {}
  n_boot = int(config.train.get("bootstrap", STUDY_KEYS["bootstrap"]))
  for name in models_of(config):
    per_seed = []
    for k in range(seeds_of(config)):
      predict, cfg, params = classifier_checkpoints.load_classifier(
          checkpoint_dir(workdir, name, k)
      )
      s = np.asarray(predict(jax.tree.map(np.asarray, test)))
      if k == 0:
        thr = (
            0.5
            if cfg.loss == "bce"
            else evaluation.fit_threshold(train.label, np.asarray(predict(train)))
        )
        scores[name] = s
        results[name] = evaluation.grouped_metrics(test, s, thr)
        if cfg.loss == "bce":  # the probabilities as the planner reads them, and before calibration
          # the same parameters with the identity's Platt scaling, through the same compiled
          # apply (the scaling is data there)
          raw = np.asarray(
              classifier_checkpoints.predictor(cfg, params)(jax.tree.map(np.asarray, test))
          )
          results[name]["calibration"] = evaluation.calibration_metrics(test.label, s, raw)
        if (
            cfg.loss == "mse"
        ):  # how well the regression predicts its own target (test.cost holds it)
          results[name]["regression"] = evaluation.regression_metrics(np.asarray(test.cost), s)
      per_seed.append(s)
    results[name].update(_spread(test.label, per_seed, groups, n_boot))
  return scores, results


def _validation_edges(config, n: int, groups, seed_index: int):
  """The training edges the first model of ``config`` holds out for validation at its
  ``seed_index``-th seed (the split the full-strength trees stop on)."""
  cfg = train_config(config, models_of(config)[0], seed_index)
  return classifier_train.validation_split(cfg, n, groups)[1]


STRONGEST = ("tree_full", "tree")  # the baseline each model is compared with, the first present


def paired_with_strongest(test, scores, results, groups, n_boot: int) -> dict:
  """{model: its AUC and AP minus the strongest baseline's on the same test edges, with paired
  intervals by test rollout}: each learned model against the first of :data:`STRONGEST` that
  was scored; {} where none was."""
  ref = next((b for b in STRONGEST if b in scores), None)
  if ref is None:
    return {}
  y = np.asarray(test.label)
  return {
      name: {"against": ref, **intervals.paired_bootstrap(y, scores[ref], s, groups, n_boot)}
      for name, s in scores.items()
      if name not in baselines.BASELINES
  }


def _score_baselines(config, train, test, groups) -> tuple:
  """(scores, results) of every baseline of ``config.train.baselines``; the trees at every
  training seed."""
  scores, results = {}, {}
  n_boot = int(config.train.get("bootstrap", STUDY_KEYS["bootstrap"]))
  val_groups, weights = _split_groups_and_weights(config)
  for name in baselines_of(config):
    seeds = range(seeds_of(config)) if name.startswith("tree") else range(1)
    base = int(config.train.seed)
    per_seed = [
        baselines.baseline_scores(
            name,
            train,
            test,
            seed=base + k,
            weights=weights,
            val=_validation_edges(config, len(train.label), val_groups, k),
        )
        for k in seeds
    ]
    s = per_seed[0]
    if name == "variance":
      thr = evaluation.variance_baseline(train, test)["threshold"]
    elif name == "lookahead":
      thr = evaluation.fit_threshold(
          train.label, baselines.lookahead_prior(train.lookahead, train.label, train.lookahead)
      )
    else:
      thr = 0.5  # class-balanced trees: 0.5 is the balanced decision
    scores[name] = s
    results[name] = evaluation.grouped_metrics(test, s, thr)
    results[name].update(_spread(test.label, per_seed, groups, n_boot))
  return scores, results


def _score_shipped(config, test, groups, log=print) -> tuple:
  """(scores, results) of the shipped default classifier (``classifier.shipped``) on the run's
  own test edges, as ``shipped_<name>``, where the package ships one and the run's collection
  made its inputs under the same settings (edge patch, sensors, memory); ({}, {}) otherwise."""
  from superedge_jax.classifier import shipped

  name = shipped.DEFAULT
  if "collect" not in config or name not in shipped.names():
    return {}, {}
  own = shipped.collection_of(name)
  diff = (
      rollout_config.input_differences(rollout_config.config_from_dict(config), own) if own else []
  )
  if own is None or diff:
    why = "records no collection settings" if own is None else f"{diff[0][0]} differs"
    log(f"shipped classifier {name}: not scored here ({why})")
    return {}, {}
  predict, cfg, _ = classifier_checkpoints.load_classifier(name)
  s = np.asarray(predict(test), np.float64)
  res = evaluation.grouped_metrics(test, s, 0.5)  # calibrated probabilities: 0.5
  n_boot = int(config.train.get("bootstrap", STUDY_KEYS["bootstrap"]))
  res.update(_spread(test.label, [s], groups, n_boot))
  return {f"shipped_{name}": s}, {f"shipped_{name}": res}


def evaluate_classifiers(config, workdir, log=print, out=None) -> dict:
  """Scores the models of ``config`` trained under ``workdir/checkpoints``, the shipped
  classifier (where it reads this run's inputs: :func:`_score_shipped`) and the baselines of
  ``config.train.baselines`` on its test data, each with its 95% bootstrap interval by test
  rollout and its mean and spread over the training seeds; writes ``metrics.json`` and
  figures to ``out`` (default: ``workdir``)."""
  validate_config(config)
  workdir = Path(workdir)
  out = workdir if out is None else Path(out)
  out.mkdir(parents=True, exist_ok=True)
  train, test = load_data(config)
  groups = _test_groups(config, len(test.label))
  scores, results = _score_models(config, workdir, train, test, groups)
  calibrated = {k: scores[k] for k, v in results.items() if "calibration" in v}
  sh_scores, sh_results = _score_shipped(config, test, groups, log)
  scores.update(sh_scores)
  results.update(sh_results)
  b_scores, b_results = _score_baselines(config, train, test, groups)
  scores.update(b_scores)
  results.update(b_results)
  y = np.asarray(test.label)
  summary = {
      "n_test": int(len(y)),
      "positive_fraction": float(y.mean()),
      "test_rollouts": int(len(np.unique(groups))),
      "naive_auc": 0.5,
      "naive_ap": float(y.mean()),
      "seeds": seeds_of(config),
      "learned": models_of(config),
      "baselines": baselines_of(config),
      "models": {
          k: {m: v["overall"][m] for m in ("auc", "ap", "accuracy", "precision", "recall")}
          for k, v in results.items()
      },
  }
  for k, v in results.items():
    iv = v["intervals"]
    summary["models"][k].update(
        auc_ci=iv["auc_ci"],
        ap_ci=iv["ap_ci"],
        auc_seeds=v["seeds"]["auc"],
        ap_seeds=v["seeds"]["ap"],
    )
  summary["by_distance"] = {
      k: {b: {"n": r["n"], "auc": r.get("auc")} for b, r in v["by_distance"].items()}
      for k, v in results.items()
  }
  summary["by_lookahead"] = {
      k: {b: {"n": r["n"], "auc": r.get("auc")} for b, r in v["by_lookahead"].items()}
      for k, v in results.items()
  }
  n_boot = int(config.train.get("bootstrap", STUDY_KEYS["bootstrap"]))
  summary["paired_vs_strongest_baseline"] = paired_with_strongest(
      test, scores, results, groups, n_boot
  )
  for k, v in results.items():
    if "regression" in v:
      summary["models"][k]["regression"] = v["regression"]
    if "calibration" in v:
      summary["models"][k].update(ece=v["calibration"]["ece"], ece_raw=v["calibration"]["ece_raw"])
  write_json(out / "metrics.json", {"summary": summary, "details": results})
  _figures(out / "figures", test, y, scores, results, calibrated)
  for k, v in summary["models"].items():
    lo, hi = v["auc_ci"]
    sd = v["auc_seeds"]
    spread = (
        f", {sd['mean']:.3f} +- {sd['std']:.3f} over {sd['seeds']} seeds" if sd["seeds"] > 1 else ""
    )
    log(
        f"{k:14s} AUC {v['auc']:.3f} [{_f(lo)}, {_f(hi)}]{spread}  AP {v['ap']:.3f}  "
        f"(naive AUC 0.500, AP {summary['naive_ap']:.3f})"
    )
  return summary


def _f(x):
  return "-" if x is None else f"{x:.3f}"


def _figures(figs, test, y, scores, results, calibrated):
  figs.mkdir(parents=True, exist_ok=True)
  plots.roc_pr_figure(y, scores, figs / "roc_pr.png")
  if "variance" in scores:
    plots.variance_histogram(y, scores["variance"], figs / "variance_hist.png")
  first = next((k for k in scores if k in results and k not in ("variance", "lookahead")), None)
  plots.gallery(test, figs / "gallery.png", p=None if first is None else scores[first])
  plots.auc_vs_lookahead(results, figs / "auc_vs_lookahead.png")
  plots.auc_vs_distance(results, figs / "auc_vs_distance.png")
  if calibrated:
    plots.reliability_figure(y, calibrated, figs / "reliability.png")
