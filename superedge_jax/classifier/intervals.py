"""Bootstrap intervals of AUC and AP resampled by rollout, and summaries over training seeds.

An edge's label is not independent of its neighbours': one failure labels about ten edges of
its rollout, so resampling edges would give intervals far too narrow. :func:`grouped_bootstrap`
resamples whole groups (rollouts) with replacement; each draw weighs every edge by how often
its group was drawn, and the weighted AUC and AP (scikit-learn's definitions with
``sample_weight``, ties as one threshold) are computed for all draws at once on one sort.
"""

from __future__ import annotations

import numpy as np


def _sorted_blocks(labels, scores):
  """Descending score order and the index of the last edge of each tied-score block."""
  s = np.asarray(scores, np.float64)
  order = np.argsort(-s, kind="mergesort")
  s = s[order]
  last = np.nonzero(np.r_[s[1:] != s[:-1], True])[0]
  return order, last


def weighted_auc_ap(labels, scores, weights):
  """(AUC (B,), AP (B,)) of ``scores`` against 0/1 ``labels`` under each row of ``weights``
  (B, N) (a draw's multiplicities; ties as one threshold). NaN where a row weighs no positive
  or no negative."""
  y = np.asarray(labels) > 0.5
  w = np.atleast_2d(np.asarray(weights, np.float64))
  order, last = _sorted_blocks(y, scores)
  yw = y[order]
  wp = np.where(yw, w[:, order], 0.0)
  wn = np.where(yw, 0.0, w[:, order])
  tp = np.cumsum(wp, axis=1)[:, last]  # at each distinct threshold, descending
  fp = np.cumsum(wn, axis=1)[:, last]
  P, N = tp[:, -1], fp[:, -1]
  tp0 = np.concatenate([np.zeros((len(w), 1)), tp], axis=1)
  fp0 = np.concatenate([np.zeros((len(w), 1)), fp], axis=1)
  with np.errstate(invalid="ignore", divide="ignore"):
    auc = np.sum(np.diff(fp0, axis=1) * (tp0[:, 1:] + tp0[:, :-1]), axis=1) / (2 * P * N)
    prec = np.where(tp + fp > 0, tp / np.where(tp + fp > 0, tp + fp, 1.0), 0.0)
    ap = np.sum(np.diff(tp0, axis=1) * prec, axis=1) / P
  bad = (P <= 0) | (N <= 0)
  return np.where(bad, np.nan, auc), np.where(bad, np.nan, ap)


def grouped_bootstrap(
    labels, scores, groups, n_boot: int = 1000, seed: int = 0, level: float = 0.95, block: int = 100
) -> dict:
  """AUC and AP with their ``level`` percentile intervals over ``n_boot`` draws of whole
  ``groups`` (one id per edge, e.g. its rollout) with replacement. Draws that hold one class
  only are left out and counted (``dropped``)."""
  y = np.asarray(labels)
  g = np.asarray(groups)
  if not (y.shape == np.shape(scores) == g.shape) or y.ndim != 1 or len(y) == 0:
    raise ValueError(
        f"grouped_bootstrap: labels {y.shape}, scores {np.shape(scores)} and groups {g.shape} "
        f"must be equal, non-empty 1-D"
    )
  if int(n_boot) < 1 or not 0 < level < 1:
    raise ValueError(
        f"grouped_bootstrap: n_boot must be >= 1 and level in (0, 1), got {n_boot}, {level}"
    )
  uniq, inv = np.unique(g, return_inverse=True)
  auc0, ap0 = weighted_auc_ap(y, scores, np.ones((1, len(y))))
  rng = np.random.default_rng(int(seed))
  aucs, aps = [], []
  for start in range(0, int(n_boot), int(block)):
    b = min(int(block), int(n_boot) - start)
    draws = rng.integers(0, len(uniq), (b, len(uniq)))
    mult = np.zeros((b, len(uniq)))
    np.add.at(mult, (np.arange(b)[:, None], draws), 1.0)
    a, p = weighted_auc_ap(y, scores, mult[:, inv])
    aucs.append(a)
    aps.append(p)
  aucs, aps = np.concatenate(aucs), np.concatenate(aps)
  ok = np.isfinite(aucs)
  q = [(1 - level) / 2 * 100, (1 + level) / 2 * 100]
  ci = lambda v: [float(x) for x in np.percentile(v[ok], q)] if ok.any() else [None, None]  # noqa: E731
  return {
      "auc": float(auc0[0]),
      "auc_ci": ci(aucs),
      "ap": float(ap0[0]),
      "ap_ci": ci(aps),
      "groups": int(len(uniq)),
      "n_boot": int(n_boot),
      "dropped": int((~ok).sum()),
      "level": level,
  }


def paired_bootstrap(
    labels, scores_a, scores_b, groups, n_boot: int = 1000, seed: int = 0, level: float = 0.95
) -> dict:
  """AUC and AP of ``scores_b`` minus those of ``scores_a`` on the same edges, with ``level``
  percentile intervals over ``n_boot`` draws of whole ``groups`` (the same draws for both),
  and the share of draws in which ``b``'s AUC is not above ``a``'s (``p_auc_not_above``)."""
  y, g = np.asarray(labels), np.asarray(groups)
  if not (y.shape == np.shape(scores_a) == np.shape(scores_b) == g.shape) or y.ndim != 1:
    raise ValueError(
        f"paired_bootstrap: labels {y.shape}, scores {np.shape(scores_a)}, {np.shape(scores_b)} "
        f"and groups {g.shape} must be equal 1-D"
    )
  if int(n_boot) < 1 or not 0 < level < 1:
    raise ValueError(f"paired_bootstrap: n_boot >= 1 and level in (0, 1), got {n_boot}, {level}")
  uniq, inv = np.unique(g, return_inverse=True)
  rng = np.random.default_rng(int(seed))
  mult = np.zeros((int(n_boot), len(uniq)))
  np.add.at(mult, (np.arange(int(n_boot))[:, None], rng.integers(0, len(uniq), mult.shape)), 1.0)
  w = np.concatenate([np.ones((1, len(y))), mult[:, inv]])
  auc_a, ap_a = weighted_auc_ap(y, scores_a, w)
  auc_b, ap_b = weighted_auc_ap(y, scores_b, w)
  d_auc, d_ap = auc_b - auc_a, ap_b - ap_a
  ok = np.isfinite(d_auc[1:])
  q = [(1 - level) / 2 * 100, (1 + level) / 2 * 100]
  ci = lambda v: [float(x) for x in np.percentile(v[1:][ok], q)] if ok.any() else [None, None]  # noqa: E731
  return {
      "delta_auc": float(d_auc[0]),
      "delta_auc_ci": ci(d_auc),
      "delta_ap": float(d_ap[0]),
      "delta_ap_ci": ci(d_ap),
      "p_auc_not_above": float(np.mean(d_auc[1:][ok] <= 0)) if ok.any() else None,
      "groups": int(len(uniq)),
      "n_boot": int(n_boot),
      "dropped": int((~ok).sum()),
      "level": level,
  }


def seed_summary(values) -> dict:
  """Mean, standard deviation (ddof 1; 0 for one seed) and the values of a metric over seeds."""
  v = np.asarray([x for x in values if x is not None], np.float64)
  if v.size == 0:
    return {"mean": None, "std": None, "seeds": 0, "values": []}
  return {
      "mean": float(v.mean()),
      "std": float(v.std(ddof=1)) if v.size > 1 else 0.0,
      "seeds": int(v.size),
      "values": [float(x) for x in v],
  }
