"""Evaluating edge classifiers on a test set: overall, by look-ahead index, and by how much
of the edge region was observed; the variance baseline's threshold is fit on training data."""
from __future__ import annotations

from typing import Dict

import jax.numpy as jnp
import numpy as np

from superedge_jax import metrics as ME
from superedge_jax import models as M

COMPLETENESS_BINS = (0.0, 0.25, 0.5, 0.75, 1.0001)


def observed_fraction(batch) -> np.ndarray:
  return np.asarray(jnp.mean(batch.counts > 0, axis=(-2, -1)))


def fit_threshold(labels, scores) -> float:
  """The score threshold with the best accuracy on (training) data."""
  s = np.asarray(scores, np.float64)
  y = np.asarray(labels) > 0.5
  cand = np.unique(s)
  if len(cand) > 512:
    cand = np.quantile(s, np.linspace(0, 1, 513))
  acc = [np.mean((s >= t) == y) for t in cand]
  return float(cand[int(np.argmax(acc))])


def variance_baseline(train_batch, test_batch) -> Dict:
  tr = np.asarray(M.variance_score(train_batch.heights, train_batch.counts))
  te = np.asarray(M.variance_score(test_batch.heights, test_batch.counts))
  return {"scores": te, "threshold": fit_threshold(train_batch.label, tr), "train_scores": tr}


def _safe(labels, scores, threshold):
  y = np.asarray(labels)
  if len(y) == 0 or y.min() == y.max():
    return {"n": int(len(y)), "positive_fraction": float(y.mean()) if len(y) else None,
            "note": "single class or empty: AUC/AP undefined"}
  return ME.evaluate(y, scores, threshold)


def grouped_metrics(batch, scores, threshold) -> Dict:
  """Metrics overall, per look-ahead index and per observed-fraction bin."""
  y = np.asarray(batch.label)
  s = np.asarray(scores)
  out = {"overall": ME.evaluate(y, s, threshold, what="test labels"), "by_lookahead": {}, "by_completeness": {}}
  look = np.asarray(batch.lookahead)
  for k in np.unique(look):
    m = look == k
    out["by_lookahead"][str(int(k))] = _safe(y[m], s[m], threshold)
  frac = observed_fraction(batch)
  for lo, hi in zip(COMPLETENESS_BINS[:-1], COMPLETENESS_BINS[1:]):
    m = (frac >= lo) & (frac < hi)
    out["by_completeness"][f"{lo:.2f}-{min(hi, 1.0):.2f}"] = _safe(y[m], s[m], threshold)
  return out
