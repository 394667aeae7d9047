"""Test-time mirroring and seed ensembles of trained classifiers.

Two cheap ways to get more out of checkpoints already trained: the mean logit of a patch and
its mirror across the edge axis (the symmetry the training's ``mirror`` augmentation teaches;
one of the ``dihedral`` eight), and the mean logit of a model's training seeds. Each seed's
mirrored score is also measured on that seed's own validation split (rebuilt from its seed,
as ``train.fit`` drew it), the split the choice between them belongs to; the ensembles have
no common validation split (each seed holds out other rollouts), so they are test figures
only, beside the seeds they average.
"""

from __future__ import annotations

import json
from pathlib import Path

import jax
import numpy as np

from superedge_jax.classifier import intervals
from superedge_jax.classifier import metrics
from superedge_jax.classifier import checkpoints as classifier_checkpoints
from superedge_jax.classifier import encoding as classifier_encoding
from superedge_jax.classifier import train as classifier_train
from superedge_jax.classifier.study import checkpoint_dir
from superedge_jax.data import dataset
from superedge_jax.data.batch import EdgeBatch


def checkpoint_logits(cfg, params, batch: EdgeBatch) -> tuple:
  """(logits of ``batch``, logits of its mirrored patches) of a trained model: the network
  input mirrored by ``encoding.mirror`` (the scalar inputs, the patch statistics among them, do
  not change under it), through ``train.predict_outputs``' one compiled program per
  architecture."""
  model = classifier_train.build_model(cfg)
  x, aux = classifier_encoding.make_inputs(batch, cfg.spec)
  out = lambda v: np.asarray(classifier_train.predict_outputs(model, params, v, aux))  # noqa: E731
  return out(x), out(classifier_encoding.mirror(x))


def _auc(y, s) -> float:
  return float(metrics.roc_auc(y, s))


def study(
    train_path,
    test_path,
    workdir,
    models,
    seeds: int,
    heights: str = "observed",
    label: str = "failure",
    val_split: str = "rollout",
    n_boot: int = 1000,
) -> dict:
  """Per model of ``workdir/checkpoints``: every seed's validation and test AUC without and
  with the mirror, and the seeds' mean logit on test (without and with the mirror) with its
  95% interval by test rollout."""
  train = jax.tree.map(np.asarray, dataset.load_labelled(train_path, label, "cost", heights))
  test = jax.tree.map(np.asarray, dataset.load_labelled(test_path, label, "cost", heights))
  groups = None if val_split == "example" else dataset.load_field(train_path, val_split)
  test_groups = dataset.load_field(test_path, "rollout")
  y = test.label
  out = {}
  for name in models:
    rows, plain, mirrored = [], [], []
    for k in range(int(seeds)):
      cfg, bundle = classifier_checkpoints.load_classifier_bundle(checkpoint_dir(workdir, name, k))
      t0, t1 = checkpoint_logits(cfg, bundle["params"], test)
      _, va = classifier_train.validation_split(cfg, len(train.label), groups)
      val = jax.tree.map(lambda a: a[va], train)
      v0, v1 = checkpoint_logits(cfg, bundle["params"], val)
      rows.append(
          {
              "seed": int(cfg.seed),
              "val_auc": _auc(val.label, v0),
              "val_auc_mirror": _auc(val.label, (v0 + v1) / 2),
              "test_auc": _auc(y, t0),
              "test_auc_mirror": _auc(y, (t0 + t1) / 2),
          }
      )
      plain.append(t0)
      mirrored.append((t0 + t1) / 2)
    res = {"seeds": rows}
    for key, logits in (("ensemble", plain), ("ensemble_mirror", mirrored)):
      s = np.mean(logits, axis=0)
      iv = intervals.grouped_bootstrap(y, s, test_groups, n_boot)
      res[key] = {"auc": _auc(y, s), "auc_ci": iv["auc_ci"]}
    out[name] = res
  return out


def study_of_run(run, heights: str = "observed", models: str = "") -> dict:
  """:func:`study` of a finished main-job run folder (its ``config.json`` gives the models,
  seeds, label and validation split; ``models`` narrows them): the run's ``studies/all``
  classifiers, or with ``heights="true"`` the privileged ones of a ``ceiling=True`` run."""
  run = Path(run)
  if heights not in ("observed", "true"):
    raise ValueError(f"config.heights must be 'observed' or 'true', got {heights!r}")
  if not (run / "config.json").exists():
    raise FileNotFoundError(
        f"config.run={str(run)!r}: no config.json there (a finished run folder)"
    )
  rc = json.loads((run / "config.json").read_text())
  work = run / "studies" / "all"
  return study(
      run / "dataset" / "train",
      run / "dataset" / "test",
      work / "privileged" if heights == "true" else work,
      [m for m in str(models or rc["models"]).split(",") if m],
      int(rc["train"]["seeds"]),
      heights,
      rc["train"].get("label", "failure"),
      rc["train"].get("val_split", "rollout"),
  )


def summary_lines(res: dict) -> list:
  """One line per model and seed (validation and test AUC, without -> with the mirror) and
  one per model's seed ensemble."""
  lines = []
  for name, r in res.items():
    for s in r["seeds"]:
      lines.append(
          f"{name:8s} seed {s['seed']}: val {s['val_auc']:.3f} -> mirrored {s['val_auc_mirror']:.3f}"
          f"  test {s['test_auc']:.3f} -> {s['test_auc_mirror']:.3f}"
      )
    e, m = r["ensemble"], r["ensemble_mirror"]
    lines.append(
        f"{name:8s} seed ensemble: test {e['auc']:.3f} [{e['auc_ci'][0]:.3f}, {e['auc_ci'][1]:.3f}]"
        f", mirrored {m['auc']:.3f} [{m['auc_ci'][0]:.3f}, {m['auc_ci'][1]:.3f}]"
    )
  return lines
