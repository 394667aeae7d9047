"""Classification metrics in pure JAX: ROC and precision-recall curves, AUC, AP, and
threshold metrics, with static shapes (curves are padded to n + 1 points plus a mask).

Conventions follow scikit-learn (``roc_curve(drop_intermediate=False)``,
``precision_recall_curve``, ``average_precision_score``): one curve point per distinct
score, ties handled as one threshold. ``label = 1`` is the positive (untraversable) class.
The jittable functions assume both classes are present; :func:`check_binary_labels` (and
:func:`evaluate`, which calls it) raises a clear error otherwise instead of returning NaN.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np


class Curve(NamedTuple):
  """A ROC or precision-recall curve padded to a static length, with the mask of its valid prefix."""

  x: jax.Array  # (n + 1,) fpr (ROC) or recall (PR)
  y: jax.Array  # (n + 1,) tpr (ROC) or precision (PR)
  thresholds: jax.Array  # (n + 1,)
  valid: jax.Array  # (n + 1,) bool, a prefix


def check_binary_labels(labels, what: str = "labels") -> None:
  y = np.asarray(labels)
  if y.size == 0:
    raise ValueError(f"{what} is empty: no examples to evaluate")
  vals = np.unique(y)
  if not np.all(np.isin(vals, [0, 1])):
    raise ValueError(f"{what} must be 0/1, found values {vals[:10].tolist()}")
  if len(vals) < 2:
    raise ValueError(
        f"{what} hold a single class ({int(vals[0])}: {y.size} examples); ROC AUC and AP "
        f"need both traversable (0) and untraversable (1) examples"
    )


def _counts(labels, scores):
  """Cumulative (tps, fps) at each distinct threshold, compacted to the front."""
  y = jnp.asarray(labels, jnp.float32)
  s = jnp.asarray(scores, jnp.float32)
  n = s.shape[0]
  order = jnp.argsort(-s, stable=True)
  s, y = s[order], y[order]
  last = jnp.concatenate([s[1:] != s[:-1], jnp.array([True])])
  tps = jnp.cumsum(y)
  fps = jnp.cumsum(1.0 - y)
  pos = jnp.argsort(~last, stable=True)  # distinct-threshold entries first, in order
  k = jnp.sum(last)
  m = jnp.arange(n) < k
  idx = jnp.where(m, pos, pos[k - 1])  # pad with the last (all-inclusive) point
  return tps[idx], fps[idx], s[idx], m, k


def roc_curve(labels, scores) -> Curve:
  tps, fps, thr, m, k = _counts(labels, scores)
  fpr = jnp.concatenate([jnp.zeros(1), fps / fps[-1]])
  tpr = jnp.concatenate([jnp.zeros(1), tps / tps[-1]])
  thr = jnp.concatenate([jnp.array([jnp.inf]), thr])
  return Curve(fpr, tpr, thr, jnp.concatenate([jnp.array([True]), m]))


def roc_auc(labels, scores) -> jax.Array:
  """Trapezoidal area under the ROC curve, summed over the curve's valid steps only, on the
  integer-valued (tp, fp) counts and normalised once at the end: the padded tail of the static
  shape contributes exactly 0 (under ``jit`` the padded rates need not round identically)."""
  tps, fps, _, m, _ = _counts(labels, scores)
  tp = jnp.concatenate([jnp.zeros(1), tps])
  fp = jnp.concatenate([jnp.zeros(1), fps])
  step = jnp.where(m, fp[1:] - fp[:-1], 0.0)
  area = jnp.sum(step * (tp[1:] + tp[:-1])) / 2
  return area / (tps[-1] * fps[-1])


def precision_recall_curve(labels, scores) -> Curve:
  """Recall decreasing from its first point, precision 1 at recall 0 as the last valid point."""
  tps, fps, thr, m, k = _counts(labels, scores)
  n = tps.shape[0]
  prec = jnp.where(tps + fps > 0, tps / jnp.maximum(tps + fps, 1), 0.0)
  rec = tps / tps[-1]
  # reverse the valid prefix (k points), then append (recall 0, precision 1)
  i = jnp.arange(n + 1)
  src = jnp.clip(k - 1 - i, 0, n - 1)
  rec_r = jnp.where(i < k, rec[src], 0.0)
  prec_r = jnp.where(i < k, prec[src], 1.0)
  thr_r = jnp.where(i < k, thr[src], jnp.inf)
  return Curve(rec_r, prec_r, thr_r, i <= k)


def average_precision(labels, scores) -> jax.Array:
  """sum_n (R_n - R_{n-1}) P_n over distinct thresholds (scikit-learn's definition)."""
  c = precision_recall_curve(labels, scores)
  step = jnp.where(c.valid[1:], c.x[:-1] - c.x[1:], 0.0)
  return jnp.sum(step * c.y[:-1])


class ThresholdMetrics(NamedTuple):
  """Accuracy, precision, recall and F1 at one score threshold."""

  accuracy: jax.Array
  precision: jax.Array
  recall: jax.Array
  f1: jax.Array


def threshold_metrics(labels, scores, threshold=0.5) -> ThresholdMetrics:
  y = jnp.asarray(labels) > 0.5
  p = jnp.asarray(scores) >= threshold
  tp = jnp.sum(p & y)
  fp = jnp.sum(p & ~y)
  fn = jnp.sum(~p & y)
  acc = jnp.mean(p == y)
  prec = jnp.where(tp + fp > 0, tp / jnp.maximum(tp + fp, 1), 0.0)
  rec = jnp.where(tp + fn > 0, tp / jnp.maximum(tp + fn, 1), 0.0)
  f1 = jnp.where(prec + rec > 0, 2 * prec * rec / jnp.maximum(prec + rec, 1e-12), 0.0)
  return ThresholdMetrics(acc, prec, rec, f1)


_roc_auc = jax.jit(roc_auc)
_ap = jax.jit(average_precision)
_thr = jax.jit(threshold_metrics)


def evaluate(labels, scores, threshold=0.5, what="labels") -> dict:
  """AUC, AP and threshold metrics, with the naive-classifier references. Checks labels."""
  check_binary_labels(labels, what)
  scores = np.asarray(scores, np.float32)
  if not np.all(np.isfinite(scores)):
    raise ValueError(f"scores contain {int((~np.isfinite(scores)).sum())} non-finite values")
  labels = np.asarray(labels, np.float32)
  t = _thr(labels, scores, threshold)
  return {
      "auc": float(_roc_auc(labels, scores)),
      "ap": float(_ap(labels, scores)),
      "accuracy": float(t.accuracy),
      "precision": float(t.precision),
      "recall": float(t.recall),
      "f1": float(t.f1),
      "threshold": float(threshold),
      "n": int(labels.size),
      "positive_fraction": float(labels.mean()),
      "naive_auc": 0.5,
      "naive_ap": float(labels.mean()),
  }
