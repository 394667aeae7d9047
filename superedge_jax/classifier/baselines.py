"""Strong baselines beside the learned models, on the same test edges: the height variance,
a look-ahead prior, and gradient-boosted trees on mask-aware patch statistics.

- ``variance``: the variance of the observed cells' heights (``models.variance_score``);
- ``lookahead``: the training failure rate of the edge's look-ahead index (the overall rate
  for an index the training set lacks): what the plan position alone says;
- ``tree``: scikit-learn's ``HistGradientBoostingClassifier`` on :func:`patch_features` of the
  observed cells (statistics over the cells holding points only, unseen cells never read as
  heights) and the robot-to-edge distance: the inputs a planner has for every edge, as the
  learned models;
- ``tree_lookahead``: the same trees with the look-ahead index added (the planner judges
  edges off any one plan, so no learned model reads it; shown as what it adds);
- ``tree_full``: the trees at full strength: :func:`full_features` (the statistics above, more
  mask-aware ones, and the raw G x G patch with every unseen cell a missing value, NaN, which
  the trees route natively), early stopping on a validation split of the training edges
  (whole rollouts, the split a learned model of the same seed holds out), up to 1,000 rounds.

Everything here is NumPy / scikit-learn: the baselines are scored offline, never inside a
compiled rollout.
"""

from __future__ import annotations

import warnings

import numpy as np

BASELINES = ("variance", "lookahead", "tree", "tree_lookahead", "tree_full")
FEATURES = (
    "observed_share",
    "log_points",
    "variance",
    "range",
    "max_step",
    "strip_variance",
    "strip_range",
    "strip_max_step",
    "max_above_median",
    "max_below_median",
    "median",
    "front_share",
    "distance",
)
# scikit-learn's early stopping ("auto": on from 10,000 training edges, on its own held-out share)
TREE_SETTINGS = {
    "max_iter": 300,
    "learning_rate": 0.05,
    "max_leaf_nodes": 31,
    "l2_regularization": 1.0,
    "early_stopping": "auto",
    "validation_fraction": 0.15,
    "n_iter_no_change": 30,
}


def _masked_stats(h, m):
  """(variance, range, median, max above median, max below median) of each example's cells
  where ``m``; 0 where fewer than 2 cells are observed."""
  n = m.sum(axis=1)
  cnt = np.maximum(n, 1)
  mean = np.where(m, h, 0.0).sum(axis=1) / cnt
  var = np.where(m, (h - mean[:, None]) ** 2, 0.0).sum(axis=1) / cnt
  hi = np.where(m, h, -np.inf).max(axis=1)
  lo = np.where(m, h, np.inf).min(axis=1)
  with warnings.catch_warnings():  # a patch without observed cells: NaN, replaced below
    warnings.simplefilter("ignore", RuntimeWarning)
    med = np.nanmedian(np.where(m, h, np.nan), axis=1)
  ok = n >= 2
  z = lambda a: np.where(ok, a, 0.0)  # noqa: E731
  return z(var), z(hi - lo), np.where(n >= 1, med, 0.0), z(hi - med), z(med - lo)


def _max_step(h, m):
  """(N,) the largest height difference between 4-neighbour cells that are both observed."""
  steps = []
  for axis in (1, 2):
    a = np.take(h, range(h.shape[axis] - 1), axis=axis)
    b = np.take(h, range(1, h.shape[axis]), axis=axis)
    both = np.take(m, range(h.shape[axis] - 1), axis=axis) & np.take(
        m, range(1, h.shape[axis]), axis=axis
    )
    steps.append(np.where(both, np.abs(a - b), 0.0).reshape(len(h), -1).max(axis=1, initial=0.0))
  return np.maximum(*steps)


def patch_features(heights, counts, distance) -> np.ndarray:
  """(N, len(FEATURES)) statistics of each edge patch's observed cells (``counts`` > 0): their
  share and the log point count; height variance, range and largest neighbour step, over the
  whole patch and over its central strip (the middle half of the rows: the edge axis of an
  edge-aligned patch); the highest and lowest cell against the median and the median itself
  (relative to the base); the share of the patch's front half (x > 0) observed; the distance."""
  h = np.asarray(heights, np.float64)
  m = np.asarray(counts) > 0
  n, g = h.shape[0], h.shape[-1]
  if h.shape != m.shape or h.ndim != 3 or np.shape(distance) != (n,):
    raise ValueError(
        f"patch_features: heights {h.shape}, counts {m.shape} and distance {np.shape(distance)} "
        f"must be (N, G, G), (N, G, G) and (N,)"
    )
  flat_h, flat_m = h.reshape(n, -1), m.reshape(n, -1)
  var, rng, med, above, below = _masked_stats(flat_h, flat_m)
  lo, hi = g // 4, g - g // 4
  s_var, s_rng, _, _, _ = _masked_stats(h[:, lo:hi].reshape(n, -1), m[:, lo:hi].reshape(n, -1))
  pts = np.log1p(np.asarray(counts, np.float64).reshape(n, -1).sum(axis=1))
  cols = [
      flat_m.mean(axis=1),
      pts,
      var,
      rng,
      _max_step(h, m),
      s_var,
      s_rng,
      _max_step(h[:, lo:hi], m[:, lo:hi]),
      above,
      below,
      med,
      m[:, :, g // 2 :].reshape(n, -1).mean(axis=1),
      np.asarray(distance, np.float64),
  ]
  return np.stack(cols, axis=1)


EXTRA_FEATURES = (
    "mean",
    "front_mean",
    "back_mean",
    "strip_median",
    "strip_observed_share",
    "log_max_count",
    "front_minus_back",
)
# the full-strength trees: more rounds, early stopping on the given validation edges
TREE_FULL_SETTINGS = {
    **TREE_SETTINGS,
    "max_iter": 1000,
    "max_leaf_nodes": 63,
    "early_stopping": True,
    "n_iter_no_change": 40,
}


def _masked_mean(h, m):
  n = m.reshape(len(h), -1).sum(axis=1)
  return np.where(n > 0, np.where(m, h, 0.0).reshape(len(h), -1).sum(axis=1) / np.maximum(n, 1), 0)


def full_features(heights, counts, distance) -> np.ndarray:
  """(N, len(FEATURES) + len(EXTRA_FEATURES) + G * G): :func:`patch_features`, the
  :data:`EXTRA_FEATURES` (the observed cells' mean height, over the patch's front (x > 0) and
  back halves and their difference, the central strip's median and observed share, the log of
  the largest count), then the raw patch row by row with NaN in every unseen cell."""
  h = np.asarray(heights, np.float64)
  c = np.asarray(counts, np.float64)
  base = patch_features(h, c, distance)
  m = c > 0
  n, g = h.shape[0], h.shape[-1]
  lo, hi = g // 4, g - g // 4
  front, back = _masked_mean(h[:, :, g // 2 :], m[:, :, g // 2 :]), _masked_mean(
      h[:, :, : g // 2], m[:, :, : g // 2]
  )
  with warnings.catch_warnings():  # a strip without observed cells: NaN, a missing value
    warnings.simplefilter("ignore", RuntimeWarning)
    strip_med = np.nanmedian(np.where(m[:, lo:hi], h[:, lo:hi], np.nan).reshape(n, -1), axis=1)
  extra = np.stack(
      [
          _masked_mean(h, m),
          front,
          back,
          strip_med,
          m[:, lo:hi].reshape(n, -1).mean(axis=1),
          np.log1p(c.reshape(n, -1).max(axis=1)),
          front - back,
      ],
      axis=1,
  )
  raw = np.where(m, h, np.nan).reshape(n, -1)
  return np.concatenate([base, extra, raw], axis=1)


def tree_full_scores(train, test, val, seed: int = 0, weights=None) -> np.ndarray:
  """The full-strength trees (:data:`TREE_FULL_SETTINGS` on :func:`full_features`), fitted on
  the training edges outside ``val`` (indices into ``train``) and stopped early on those in
  it, scoring ``test``; classes balanced as for the learned models."""
  from sklearn.ensemble import HistGradientBoostingClassifier

  val = np.asarray(val, np.int64)
  fit = np.setdiff1d(np.arange(len(train.label)), val)
  y = np.asarray(train.label) > 0.5
  if y[fit].all() or not y[fit].any() or y[val].all() or not y[val].any():
    raise ValueError(
        "tree_full baseline: its training or validation labels hold a single class "
        f"({int(y[fit].sum())} of {fit.size} and {int(y[val].sum())} of {val.size} positive)"
    )
  w = np.ones(len(y)) if weights is None else np.asarray(weights, np.float64)
  w = np.where(y, w * w[~y].sum() / max(w[y].sum(), 1e-12), w)
  X = full_features(train.heights, train.counts, train.distance)
  clf = HistGradientBoostingClassifier(random_state=int(seed), **TREE_FULL_SETTINGS)
  clf.fit(
      X[fit], y[fit], sample_weight=w[fit], X_val=X[val], y_val=y[val], sample_weight_val=w[val]
  )
  return clf.predict_proba(full_features(test.heights, test.counts, test.distance))[:, 1]


def lookahead_prior(train_lookahead, train_labels, test_lookahead) -> np.ndarray:
  """Each test edge's score: the training failure rate at its look-ahead index (the overall
  training rate where the training set has no edge at that index)."""
  tl, y = np.asarray(train_lookahead), np.asarray(train_labels, np.float64)
  if len(tl) == 0:
    raise ValueError("lookahead_prior: the training set is empty")
  rates = {int(k): float(y[tl == k].mean()) for k in np.unique(tl)}
  overall = float(y.mean())
  return np.array([rates.get(int(k), overall) for k in np.asarray(test_lookahead)], np.float64)


def tree_scores(train, test, seed: int = 0, lookahead: bool = False, weights=None) -> np.ndarray:
  """Gradient-boosted trees (:data:`TREE_SETTINGS`) on :func:`patch_features` (and the look-ahead index
  with ``lookahead``), trained on ``train`` and scoring ``test`` (EdgeBatches); the class
  balance is the learned models' ("balanced")."""
  from sklearn.ensemble import HistGradientBoostingClassifier

  def feats(b):
    f = patch_features(b.heights, b.counts, b.distance)
    return (
        np.concatenate([f, np.asarray(b.lookahead, np.float64)[:, None]], axis=1)
        if lookahead
        else f
    )

  y = np.asarray(train.label) > 0.5
  if y.all() or not y.any():
    raise ValueError("tree baseline: the training labels hold a single class")
  w = np.ones(len(y)) if weights is None else np.asarray(weights, np.float64)
  w = np.where(y, w * w[~y].sum() / max(w[y].sum(), 1e-12), w)
  clf = HistGradientBoostingClassifier(random_state=int(seed), **TREE_SETTINGS)
  clf.fit(feats(train), y, sample_weight=w)
  return clf.predict_proba(feats(test))[:, 1]


def baseline_scores(name: str, train, test, seed: int = 0, weights=None, val=None) -> np.ndarray:
  """Test scores of baseline ``name`` (see :data:`BASELINES`), fitted on ``train``; ``val``:
  the validation edges of ``train`` that ``tree_full`` stops on (needed there)."""
  from superedge_jax.classifier import models

  if name == "variance":
    return np.asarray(models.variance_score(test.heights, test.counts))
  if name == "lookahead":
    return lookahead_prior(train.lookahead, train.label, test.lookahead)
  if name == "tree_full":
    if val is None:
      raise ValueError("tree_full baseline: needs the validation edges of the training set (val)")
    return tree_full_scores(train, test, val, seed, weights)
  if name in ("tree", "tree_lookahead"):
    return tree_scores(train, test, seed, lookahead=name == "tree_lookahead", weights=weights)
  raise ValueError(f"unknown baseline {name!r}; known: {BASELINES}")
