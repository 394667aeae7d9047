"""Evaluating edge classifiers on a test set: overall, by look-ahead index, by distance from the
robot at plan time, and by how much of the edge region was observed; the variance baseline's
threshold is fit on training data."""

from __future__ import annotations

from typing import Dict

import jax.numpy as jnp
import numpy as np

from superedge_jax.classifier import calibration
from superedge_jax.classifier import metrics
from superedge_jax.classifier import models

COMPLETENESS_BINS = (0.0, 0.25, 0.5, 0.75, 1.0001)
DISTANCE_BINS = (0.0, 1.0, 2.0, 3.0, 4.0, 6.0, np.inf)  # m, robot to edge at plan time


def distance_bin_names(bins=DISTANCE_BINS):
  return [f"{lo:g}-{hi:g}" for lo, hi in zip(bins[:-1], bins[1:])]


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
  tr = np.asarray(models.variance_score(train_batch.heights, train_batch.counts))
  te = np.asarray(models.variance_score(test_batch.heights, test_batch.counts))
  return {"scores": te, "threshold": fit_threshold(train_batch.label, tr), "train_scores": tr}


def _safe(labels, scores, threshold):
  y = np.asarray(labels)
  if len(y) == 0 or y.min() == y.max():
    return {
        "n": int(len(y)),
        "positive_fraction": float(y.mean()) if len(y) else None,
        "note": "single class or empty: AUC/AP undefined",
    }
  return metrics.evaluate(y, scores, threshold)


def grouped_metrics(batch, scores, threshold, distance_bins=DISTANCE_BINS) -> Dict:
  """Metrics overall, per look-ahead index, per distance bin (``distance_bins``: increasing
  edges in m, the last may be inf; bin ``lo-hi`` holds lo <= distance < hi) and per
  observed-fraction bin. Every example falls in one bin of each grouping, or it is an error."""
  y = np.asarray(batch.label)
  s = np.asarray(scores)
  out = {
      "overall": metrics.evaluate(y, s, threshold, what="test labels"),
      "by_lookahead": {},
      "by_distance": {},
      "by_completeness": {},
  }
  look = np.asarray(batch.lookahead)
  for k in np.unique(look):
    m = look == k
    out["by_lookahead"][str(int(k))] = _safe(y[m], s[m], threshold)
  edges = np.asarray(distance_bins, np.float64)
  if edges.ndim != 1 or len(edges) < 2 or np.any(np.diff(edges) <= 0) or np.isnan(edges).any():
    raise ValueError(
        f"grouped_metrics: distance_bins {tuple(distance_bins)} must be >= 2 increasing edges"
    )
  dist = np.asarray(batch.distance, np.float64)
  outside = ~((dist >= edges[0]) & (dist < edges[-1]))
  if outside.any():
    raise ValueError(
        f"grouped_metrics: {int(outside.sum())} distances outside the bins "
        f"[{edges[0]:g}, {edges[-1]:g}), e.g. {dist[outside][0]!r}"
    )
  for name, lo, hi in zip(distance_bin_names(edges), edges[:-1], edges[1:]):
    m = (dist >= lo) & (dist < hi)
    out["by_distance"][name] = _safe(y[m], s[m], threshold)
  frac = observed_fraction(batch)
  for lo, hi in zip(COMPLETENESS_BINS[:-1], COMPLETENESS_BINS[1:]):
    m = (frac >= lo) & (frac < hi)
    out["by_completeness"][f"{lo:.2f}-{min(hi, 1.0):.2f}"] = _safe(y[m], s[m], threshold)
  return out


def _ranks(x):
  """Average ranks (ties share the mean of their ranks), 1-based."""
  x = np.asarray(x, np.float64)
  order = np.argsort(x, kind="mergesort")
  r = np.empty(len(x))
  r[order] = np.arange(1, len(x) + 1)
  _, inv, cnt = np.unique(x, return_inverse=True, return_counts=True)
  sums = np.bincount(inv, weights=r)
  return (sums / cnt)[inv]


def regression_metrics(target, pred) -> Dict:
  """A regression's fit to its target: MAE, RMSE, R^2 (1 - SSE / SST; None for a constant
  target) and Spearman's rank correlation (None where either side is constant)."""
  y = np.asarray(target, np.float64)
  p = np.asarray(pred, np.float64)
  if y.shape != p.shape or y.ndim != 1 or len(y) == 0:
    raise ValueError(
        f"regression_metrics: target {y.shape} and prediction {p.shape} must be equal, non-empty 1-D"
    )
  err = p - y
  sst = float(np.sum((y - y.mean()) ** 2))
  ry, rp = _ranks(y), _ranks(p)
  const = np.ptp(y) == 0 or np.ptp(p) == 0
  return {
      "n": int(len(y)),
      "mae": float(np.mean(np.abs(err))),
      "rmse": float(np.sqrt(np.mean(err**2))),
      "r2": 1.0 - float(np.sum(err**2)) / sst if sst > 0 else None,
      "spearman": None if const else float(np.corrcoef(ry, rp)[0, 1]),
      "target_mean": float(y.mean()),
  }


def calibration_metrics(labels, probs, raw_probs=None, n_bins: int = calibration.N_BINS) -> Dict:
  """Expected calibration error of ``probs`` (and of ``raw_probs``, before calibration) and
  the reliability curve of ``probs`` (per bin: mean probability, share of positives, count)."""
  y = np.asarray(labels, np.float32)
  r = calibration.reliability(y, np.asarray(probs, np.float32), n_bins)
  out = {
      "ece": float(
          calibration.expected_calibration_error(y, np.asarray(probs, np.float32), n_bins)
      ),
      "bins": n_bins,
      "confidence": np.asarray(r.confidence).tolist(),
      "frequency": np.asarray(r.frequency).tolist(),
      "count": np.asarray(r.count).astype(int).tolist(),
  }
  if raw_probs is not None:
    out["ece_raw"] = float(
        calibration.expected_calibration_error(y, np.asarray(raw_probs, np.float32), n_bins)
    )
  return out


def overall_auc_ap(labels, scores) -> Dict:
  """{"auc", "ap"} of ``scores`` (None for both where the labels hold one class)."""
  y = np.asarray(labels)
  if len(y) == 0 or y.min() == y.max():
    return {"auc": None, "ap": None}
  m = metrics.evaluate(y, scores)
  return {"auc": m["auc"], "ap": m["ap"]}
