import numpy as np
import pytest
from sklearn import metrics as skm

from superedge_jax.classifier import metrics


def _data(seed, n=200, ties=False):
  rng = np.random.default_rng(seed)
  y = (rng.uniform(size=n) < 0.35).astype(np.float32)
  s = rng.normal(size=n) + 1.2 * y
  if ties:
    s = np.round(s, 1)  # many tied scores
  return y, s.astype(np.float32)


@pytest.mark.parametrize("seed,ties", [(0, False), (1, True), (2, True), (3, False)])
def test_auc_ap_match_sklearn(seed, ties):
  y, s = _data(seed, ties=ties)
  assert abs(float(metrics.roc_auc(y, s)) - skm.roc_auc_score(y, s)) < 1e-6
  assert abs(float(metrics.average_precision(y, s)) - skm.average_precision_score(y, s)) < 1e-6


@pytest.mark.parametrize("seed,ties", [(4, False), (5, True)])
def test_curves_match_sklearn(seed, ties):
  y, s = _data(seed, n=120, ties=ties)
  c = metrics.roc_curve(y, s)
  v = np.asarray(c.valid)
  fpr, tpr, thr = skm.roc_curve(y, s, drop_intermediate=False)
  np.testing.assert_allclose(np.asarray(c.x)[v], fpr, atol=1e-6)
  np.testing.assert_allclose(np.asarray(c.y)[v], tpr, atol=1e-6)
  np.testing.assert_allclose(np.asarray(c.thresholds)[v][1:], thr[1:], atol=1e-6)
  p = metrics.precision_recall_curve(y, s)
  v = np.asarray(p.valid)
  prec, rec, thr = skm.precision_recall_curve(y, s)
  np.testing.assert_allclose(np.asarray(p.y)[v], prec, atol=1e-6)
  np.testing.assert_allclose(np.asarray(p.x)[v], rec, atol=1e-6)
  np.testing.assert_allclose(np.asarray(p.thresholds)[v][:-1], thr, atol=1e-6)


def test_threshold_metrics_match_sklearn():
  y, s = _data(6)
  prob = 1 / (1 + np.exp(-s))
  t = metrics.threshold_metrics(y, prob, 0.5)
  pred = prob >= 0.5
  assert float(t.accuracy) == pytest.approx(skm.accuracy_score(y, pred), abs=1e-6)
  assert float(t.precision) == pytest.approx(skm.precision_score(y, pred), abs=1e-6)
  assert float(t.recall) == pytest.approx(skm.recall_score(y, pred), abs=1e-6)
  assert float(t.f1) == pytest.approx(skm.f1_score(y, pred), abs=1e-6)


def test_evaluate_references_and_single_class_error():
  y, s = _data(7)
  r = metrics.evaluate(y, s)
  assert r["naive_auc"] == 0.5 and r["naive_ap"] == pytest.approx(y.mean())
  assert r["auc"] > 0.7
  with pytest.raises(ValueError, match="single class"):
    metrics.evaluate(np.zeros(10), np.arange(10.0))
  with pytest.raises(ValueError, match="empty"):
    metrics.evaluate(np.zeros(0), np.zeros(0))
  with pytest.raises(ValueError, match="non-finite"):
    metrics.evaluate(y, np.where(np.arange(len(y)) == 3, np.nan, s))


def test_grouped_metrics_by_distance_match_sklearn_on_each_bin():
  from superedge_jax.classifier import evaluation
  from superedge_jax.data.batch import EdgeBatch

  rng = np.random.default_rng(7)
  n = 400
  y, s = _data(8, n=n)
  dist = rng.uniform(0.0, 7.0, size=n).astype(np.float32)
  dist[:3] = (0.0, 1.0, 6.0)  # bin edges go to the bin above
  batch = EdgeBatch(
      heights=np.zeros((n, 2, 2), np.float32),
      counts=np.ones((n, 2, 2), np.float32),
      label=y,
      cost=y,
      lookahead=rng.integers(0, 3, size=n).astype(np.int32),
      distance=dist,
  )
  out = evaluation.grouped_metrics(batch, s, 0.5)
  assert list(out["by_distance"]) == ["0-1", "1-2", "2-3", "3-4", "4-6", "6-inf"]
  assert sum(r["n"] for r in out["by_distance"].values()) == n
  for (lo, hi), r in zip(
      [(0, 1), (1, 2), (2, 3), (3, 4), (4, 6), (6, np.inf)], out["by_distance"].values()
  ):
    m = (dist >= lo) & (dist < hi)
    assert r["n"] == int(m.sum())
    assert abs(r["auc"] - skm.roc_auc_score(y[m], s[m])) < 1e-6
    assert abs(r["ap"] - skm.average_precision_score(y[m], s[m])) < 1e-6
  # a bin of one class only is reported, not dropped; a distance outside the bins is an error
  one = evaluation.grouped_metrics(batch._replace(label=np.where(dist < 1.0, 0.0, y)), s, 0.5)[
      "by_distance"
  ]["0-1"]
  assert "auc" not in one and one["n"] == int((dist < 1.0).sum())
  with pytest.raises(ValueError, match="outside the bins"):
    evaluation.grouped_metrics(
        batch._replace(distance=np.where(np.arange(n) == 5, -0.5, dist)), s, 0.5
    )
  with pytest.raises(ValueError, match="distance_bins"):
    evaluation.grouped_metrics(batch, s, 0.5, distance_bins=(0.0, 2.0, 1.0))


def _tied(seed, n, n_levels):
  """Heavily tied scores: ``n_levels`` distinct values (the held-out AUC > 1 case is 2)."""
  rng = np.random.default_rng(seed)
  y = (rng.uniform(size=n) < 0.3).astype(np.float32)
  s = np.clip(np.round((rng.normal(size=n) + 1.5 * y) * n_levels / 6) / n_levels, -3, 3)
  return y, s.astype(np.float32)


@pytest.mark.parametrize(
    "seed,n,levels", [(0, 1000, 2), (1, 1000, 3), (2, 5000, 10), (3, 257, 1000)]
)
def test_metrics_under_jit_and_evaluate_match_sklearn_with_ties(seed, n, levels):
  import jax

  y, s = _tied(seed, n, levels)
  auc, ap = skm.roc_auc_score(y, s), skm.average_precision_score(y, s)
  for name, got_auc, got_ap in (
      ("eager", metrics.roc_auc(y, s), metrics.average_precision(y, s)),
      ("jit", jax.jit(metrics.roc_auc)(y, s), jax.jit(metrics.average_precision)(y, s)),
      ("evaluate", metrics.evaluate(y, s)["auc"], metrics.evaluate(y, s)["ap"]),
  ):
    assert abs(float(got_auc) - auc) < 2e-6, (name, float(got_auc), auc)
    assert abs(float(got_ap) - ap) < 2e-6, (name, float(got_ap), ap)
    assert 0.0 <= float(got_auc) <= 1.0 and 0.0 <= float(got_ap) <= 1.0


def test_perfect_two_level_scores_give_auc_one_under_jit():
  # 48 positives at 0.75, 952 negatives at 0.25: scikit-learn gives 1.0; the padded steps of
  # the static-shape curve once summed to 1.0000511 under jit
  import jax

  y = np.r_[np.ones(48), np.zeros(952)].astype(np.float32)
  s = np.r_[np.full(48, 0.75), np.full(952, 0.25)].astype(np.float32)
  assert skm.roc_auc_score(y, s) == 1.0
  assert float(jax.jit(metrics.roc_auc)(y, s)) == pytest.approx(1.0, abs=1e-7)
  assert metrics.evaluate(y, s)["auc"] == pytest.approx(1.0, abs=1e-7)
  assert metrics.evaluate(y, s)["ap"] == pytest.approx(1.0, abs=1e-7)
  assert metrics.evaluate(y, 1.0 - s)["auc"] == pytest.approx(0.0, abs=1e-7)
