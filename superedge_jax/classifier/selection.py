"""Choosing the classifier's settings on the validation split, and learning curves.

``compare_variants``: every variant (a set of dotted ``train.`` / ``spec.`` key changes of the
classifier study's config) trained at several seeds on the training data alone; each is
scored by its validation AUC (the rollout-grouped validation split of ``train.fit``), never on
test. ``learning_curve``: test AUC of one configuration and of the tree baseline against the
number of training edges (whole rollouts drawn at random), with a log-linear trend.

Both write their rows to a JSON file after every trained model and skip the rows already
there, so an interrupted run resumes.
"""

from __future__ import annotations

import json
from pathlib import Path

import jax
import numpy as np

from superedge_jax.classifier import baselines
from superedge_jax.classifier import intervals
from superedge_jax.classifier import metrics
from superedge_jax.classifier import study
from superedge_jax.classifier import checkpoints as classifier_checkpoints
from superedge_jax.classifier import train as classifier_train
from superedge_jax.data import dataset


def parse_variants(text: str) -> dict:
  """``"base;paper:spec.encoding=paper,spec.stats=false;aug:train.augment=mirror,train.dropout=0.3"`` -> {name:
  {dotted key: value string}}: variants split by ';', each ``name`` or ``name:changes`` with
  comma-separated ``key=value`` changes of ``train.<key>``, ``spec.<key>`` or ``models``."""
  out = {}
  for part in [p.strip() for p in str(text).split(";") if p.strip()]:
    name, _, rest = part.partition(":")
    changes = {}
    for it in [i.strip() for i in rest.split(",") if i.strip()]:
      k, eq, v = it.partition("=")
      if not eq:
        raise ValueError(f"variant {part!r}: {it!r} is not key=value")
      if not (k.startswith("train.") or k.startswith("spec.") or k == "models"):
        raise ValueError(f"variant {part!r}: key {k!r} must be train.<key>, spec.<key> or models")
      changes[k] = v
    if name.strip() in out:
      raise ValueError(f"variant name {name.strip()!r} given twice")
    out[name.strip()] = changes
  if not out:
    raise ValueError("variants: none given")
  return out


def _apply(config, changes: dict):
  """A copy of ``config`` with ``changes`` (dotted keys, values cast to the key's type)."""
  c = config.copy_and_resolve_references()
  for k, v in changes.items():
    *path, leaf = k.split(".")
    sec = c
    for p in path:
      sec = sec[p]
    if leaf not in sec:
      raise ValueError(
          f"variant key {k!r} unknown; known in {'.'.join(path) or 'config'}: {sorted(sec.keys())}"
      )
    old = sec[leaf]
    if isinstance(old, bool):
      if v.lower() not in ("true", "false"):
        raise ValueError(f"variant key {k!r} takes true or false, got {v!r}")
      val = v.lower() == "true"
    elif isinstance(old, (int, float)) and not isinstance(old, bool) and k != "train.pos_weight":
      val = type(old)(float(v)) if isinstance(old, int) and float(v).is_integer() else float(v)
    else:
      val = v
    sec[leaf] = val
  return c


def _rows(path) -> list:
  p = Path(path)
  return json.loads(p.read_text())["rows"] if p.exists() else []


def _save(path, rows, extra) -> None:
  dataset.write_json(path, {**extra, "rows": rows})


def compare_variants(config, variants: dict, out, log=print) -> dict:
  """Trains ``config.models``' first model under each variant at ``config.train.seeds`` seeds
  and scores each on its validation split; returns (and writes to ``out``) the rows and per
  variant the mean and spread of the validation AUC, and the best variant by the mean."""
  study.validate_config(config)
  if config.data.source == "dataset":  # the test data are never read
    train = dataset.load_labelled(
        config.data.train_path,
        study.label_of(config),
        study.target_of(config),
        study.heights_of(config),
    )
  else:
    train, _ = study.load_data(config)
  groups, weights = study._split_groups_and_weights(config)
  rows = _rows(out)
  done = {(r["variant"], r["seed"]) for r in rows}
  for name, changes in variants.items():
    c = _apply(config, changes)
    study.validate_config(c)
    model = study.models_of(c)[0]
    for k in range(study.seeds_of(config)):
      if (name, k) in done:
        continue
      cfg = study.train_config(c, model, k)
      res = classifier_train.fit(cfg, train, groups=groups, weights=weights)
      rows.append(
          {
              "variant": name,
              "changes": changes,
              "model": model,
              "seed": k,
              "val_auc": res.val_auc,
              "best_epoch": res.best_epoch,
              "epochs_run": len(res.history),
              "val_loss": res.history[res.best_epoch]["val_loss"],
              "train_time_s": res.train_time_s,
          }
      )
      log(
          f"{name:24s} seed {k}: val AUC {res.val_auc:.3f} (best epoch {res.best_epoch} of {len(res.history)})"
      )
      _save(out, rows, {"examples": int(len(train.label))})
  summary = {
      v: intervals.seed_summary([r["val_auc"] for r in rows if r["variant"] == v]) for v in variants
  }
  best = max(summary, key=lambda v: summary[v]["mean"] if summary[v]["mean"] is not None else -1)
  result = {"examples": int(len(train.label)), "rows": rows, "summary": summary, "best": best}
  dataset.write_json(out, result)
  return result


def subsample_rollouts(groups, n: int, seed: int) -> np.ndarray:
  """Indices of whole groups (rollouts), drawn in a random order, until at least ``n`` edges
  (all of them where there are fewer)."""
  g = np.asarray(groups)
  uniq, inv, cnt = np.unique(g, return_inverse=True, return_counts=True)
  order = np.random.default_rng(int(seed)).permutation(len(uniq))
  take = order[: int(np.searchsorted(np.cumsum(cnt[order]), n) + 1)]
  return np.nonzero(np.isin(inv, take))[0]


def fit_trend(sizes, aucs) -> dict:
  """Least-squares AUC = a + b log10(n) over (size, AUC) pairs: the gain per tenfold data."""
  x, y = np.log10(np.asarray(sizes, np.float64)), np.asarray(aucs, np.float64)
  if len(np.unique(x)) < 2:
    raise ValueError("fit_trend: at least two training sizes are needed")
  b, a = np.polyfit(x, y, 1)
  return {
      "intercept": float(a),
      "per_decade": float(b),
      "predict": {
          str(n): float(a + b * np.log10(n)) for n in (10_000, 100_000, 200_000, 1_000_000)
      },
  }


def learning_curve(
    config, sizes, out, heights=("observed", "true"), log=print, before_row=None
) -> dict:
  """Test AUC of ``config.models``' first model and of the tree baseline, for each heights
  source, training size and seed (``config.train.seeds``); rows written to ``out`` as they
  come, each with the sizes of the training pool and test set it was drawn from and scored
  on; a trend per (heights, model). ``before_row(kind, name)``, where given, is called
  before each row still to do (the campaign writes its state and checks its budget there)."""
  rows = _rows(out)
  done = {(r["heights"], r["model"], r["size"], r["seed"]) for r in rows}
  for hsrc in heights:
    c = config.copy_and_resolve_references()
    c.train.heights = hsrc
    study.validate_config(c)
    train, test = study.load_data(c)
    groups, weights = study._split_groups_and_weights(c)
    n = len(train.label)
    groups = np.arange(n) if groups is None else groups  # synthetic data: each edge its own rollout
    weights = np.ones(n, np.float32) if weights is None else weights
    model = study.models_of(c)[0]
    for size in sizes:
      for k in range(study.seeds_of(c)):
        idx = subsample_rollouts(groups, int(size), int(c.train.seed) + 1000 * k + int(size))
        sub = jax.tree.map(lambda a: np.asarray(a)[idx], train)
        for m in (model, "tree"):
          if (hsrc, m, int(size), k) in done:
            continue
          if before_row is not None:
            before_row(f"curve {m}", f"the curve's {hsrc} {m} row at {size} edges, seed {k}")
          if m == "tree":
            s = baselines.tree_scores(sub, test, seed=k, weights=weights[idx])
          else:
            cfg = study.train_config(c, m, k)
            res = classifier_train.fit(cfg, sub, groups=groups[idx], weights=weights[idx])
            s = np.asarray(
                jax.jit(classifier_checkpoints.classifier_outputs, static_argnums=0)(
                    cfg, res.params, test
                )
            )
          auc = float(metrics.evaluate(test.label, s)["auc"])
          rows.append(
              {
                  "heights": hsrc,
                  "model": m,
                  "size": int(size),
                  "edges": int(len(idx)),
                  "seed": k,
                  "test_auc": auc,
                  # the collection drawn from: a resumed curve's rows may come from another
                  "pool_edges": int(n),
                  "test_edges": int(len(test.label)),
              }
          )
          log(f"{hsrc:8s} {m:10s} {len(idx):7d} edges seed {k}: test AUC {auc:.3f}")
          _save(out, rows, {})
  trends = {}
  for hsrc in heights:
    for m in sorted({r["model"] for r in rows if r["heights"] == hsrc}):
      rs = [r for r in rows if r["heights"] == hsrc and r["model"] == m]
      if len({r["size"] for r in rs}) >= 2:
        trends[f"{hsrc}/{m}"] = fit_trend([r["edges"] for r in rs], [r["test_auc"] for r in rs])
  result = {"rows": rows, "trends": trends}
  dataset.write_json(out, result)
  return result
