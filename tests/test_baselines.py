"""The strong baselines and the rollout-bootstrap intervals, against plain loops and scikit-learn."""

from pathlib import Path

import numpy as np
import pytest

from superedge_jax.classifier import baselines
from superedge_jax.classifier import intervals
from superedge_jax.data.batch import EdgeBatch


def _loop_features(h, c, d):
  """patch_features of one patch, written cell by cell."""
  g = h.shape[0]
  seen = [(i, j) for i in range(g) for j in range(g) if c[i, j] > 0]

  def stats(cells):
    v = np.array([h[i, j] for i, j in cells])
    if len(v) < 2:
      return 0.0, 0.0, (float(v[0]) if len(v) else 0.0)
    return float(v.var()), float(v.max() - v.min()), float(np.median(v))

  def step(rows):
    best = 0.0
    for i in rows:
      for j in range(g):
        for di, dj in ((1, 0), (0, 1)):
          k, m = i + di, j + dj
          if k in rows and m < g and c[i, j] > 0 and c[k, m] > 0:
            best = max(best, abs(h[i, j] - h[k, m]))
    return best

  var, rng, med = stats(seen)
  lo, hi = g // 4, g - g // 4
  strip = [(i, j) for i, j in seen if lo <= i < hi]
  s_var, s_rng, _ = stats(strip)
  vals = np.array([h[i, j] for i, j in seen])
  above = float(vals.max() - med) if len(seen) >= 2 else 0.0
  below = float(med - vals.min()) if len(seen) >= 2 else 0.0
  front = sum(1 for i, j in seen if j >= g // 2) / (g * g / 2)
  return [
      len(seen) / g**2,
      np.log1p(c.sum()),
      var,
      rng,
      step(range(g)),
      s_var,
      s_rng,
      step(range(lo, hi)),
      above,
      below,
      med,
      front,
      d,
  ]


def test_patch_features_match_a_cell_by_cell_loop():
  rng = np.random.default_rng(0)
  n, g = 12, 8
  h = rng.normal(-0.5, 0.1, (n, g, g))
  c = rng.integers(0, 3, (n, g, g)) * (rng.random((n, g, g)) < 0.6)
  c[0] = 0  # nothing seen
  c[1] = 0
  c[1, 3, 3] = 2  # one cell seen
  h[2] = -0.5  # flat: ties everywhere
  d = rng.uniform(0, 5, n)
  f = baselines.patch_features(np.where(c > 0, h, 0.0), c, d)
  assert f.shape == (n, len(baselines.FEATURES))
  for k in range(n):
    np.testing.assert_allclose(
        f[k], _loop_features(np.where(c[k] > 0, h[k], 0.0), c[k], d[k]), atol=1e-12
    )
  with pytest.raises(ValueError, match="patch_features"):
    baselines.patch_features(h, c[:, :4], d)


def test_lookahead_prior_is_the_training_rate_per_index():
  look = np.array([0, 0, 0, 1, 1, 2])
  y = np.array([1, 0, 0, 1, 1, 0])
  s = baselines.lookahead_prior(look, y, np.array([0, 1, 2, 5]))
  np.testing.assert_allclose(
      s, [1 / 3, 1.0, 0.0, 0.5]
  )  # index 5 unseen in training: the overall rate
  with pytest.raises(ValueError, match="empty"):
    baselines.lookahead_prior(np.zeros(0), np.zeros(0), look)


@pytest.mark.slow
def test_tree_baseline_finds_a_step_the_variance_misses():
  rng = np.random.default_rng(1)
  n, g = 3000, 8

  def make(n):
    h = (
        rng.normal(-0.5, 0.01, (n, g, g))
        + rng.uniform(-0.1, 0.1, (n, 1, 1)) * np.arange(g)[None, None, :]
    )
    y = rng.random(n) < 0.3
    col = rng.integers(1, g - 1, n)
    for i in np.nonzero(y)[0]:  # a 0.12 m step across the patch where the label is 1
      h[i, :, col[i] :] += 0.12
    c = np.ones((n, g, g))
    return EdgeBatch(
        h.astype(np.float32),
        c.astype(np.float32),
        y.astype(np.float32),
        np.zeros(n),
        np.zeros(n, np.int32),
        rng.uniform(0, 4, n).astype(np.float32),
    )

  tr, te = make(n), make(800)
  from sklearn.metrics import roc_auc_score

  tree = roc_auc_score(te.label, baselines.baseline_scores("tree", tr, te))
  var = roc_auc_score(te.label, baselines.baseline_scores("variance", tr, te))
  assert tree > 0.95 and tree > var + 0.1, (tree, var)
  with pytest.raises(ValueError, match="unknown baseline 'knn'"):
    baselines.baseline_scores("knn", tr, te)


def test_weighted_auc_ap_match_sklearn_with_ties_and_weights():
  from sklearn.metrics import average_precision_score, roc_auc_score

  rng = np.random.default_rng(2)
  y = (rng.random(400) < 0.25).astype(float)
  s = np.round(rng.normal(y, 1.0), 1)  # many ties
  w = rng.integers(0, 4, (6, 400)).astype(float)
  auc, ap = intervals.weighted_auc_ap(y, s, w)
  for i in range(6):
    np.testing.assert_allclose(auc[i], roc_auc_score(y, s, sample_weight=w[i]), rtol=1e-12)
    np.testing.assert_allclose(ap[i], average_precision_score(y, s, sample_weight=w[i]), rtol=1e-12)
  one_class = np.where(y > 0, 1.0, 0.0)[None]  # a draw of positives only
  assert np.isnan(intervals.weighted_auc_ap(y, s, one_class)[0][0])


def test_grouped_bootstrap_resamples_whole_groups():
  rng = np.random.default_rng(3)
  y = (rng.random(600) < 0.3).astype(float)
  s = rng.normal(y, 1.0)
  g = np.arange(600) // 20
  r = intervals.grouped_bootstrap(y, s, g, n_boot=400, seed=0)
  from sklearn.metrics import roc_auc_score

  assert r["auc"] == pytest.approx(roc_auc_score(y, s)) and r["groups"] == 30
  assert r["auc_ci"][0] < r["auc"] < r["auc_ci"][1]
  # copies of the same edges in one group carry no new information: intervals by group are
  # wider than by edge when each group holds 20 copies of one edge
  yc, sc = np.repeat(y[:30], 20), np.repeat(s[:30], 20)
  by_group = intervals.grouped_bootstrap(yc, sc, np.arange(600) // 20, n_boot=400)
  by_edge = intervals.grouped_bootstrap(yc, sc, np.arange(600), n_boot=400)
  width = lambda q: q["auc_ci"][1] - q["auc_ci"][0]  # noqa: E731
  assert width(by_group) > 2.5 * width(by_edge)
  assert intervals.grouped_bootstrap(y, s, g, n_boot=50, seed=4) == intervals.grouped_bootstrap(
      y, s, g, n_boot=50, seed=4
  )
  with pytest.raises(ValueError, match="must be equal"):
    intervals.grouped_bootstrap(y, s[:10], g)


def test_full_features_extend_patch_features_with_nan_for_unseen_cells():
  rng = np.random.default_rng(5)
  n, g = 6, 8
  h = rng.normal(0, 0.1, (n, g, g))
  c = (rng.random((n, g, g)) < 0.6) * rng.integers(1, 5, (n, g, g))
  c[0] = 0  # a patch without observed cells
  d = rng.uniform(0, 3, n)
  f = baselines.full_features(h, c, d)
  k = len(baselines.FEATURES)
  assert f.shape == (n, k + len(baselines.EXTRA_FEATURES) + g * g)
  np.testing.assert_allclose(f[:, :k], baselines.patch_features(h, c, d))
  raw = f[:, k + len(baselines.EXTRA_FEATURES) :].reshape(n, g, g)
  np.testing.assert_array_equal(np.isnan(raw), c == 0)  # unseen cells are missing values
  np.testing.assert_allclose(raw[c > 0], h[c > 0])
  for i in range(1, n):  # the extra statistics against a loop over the observed cells
    seen = c[i] > 0
    extra = dict(zip(baselines.EXTRA_FEATURES, f[i, k : k + len(baselines.EXTRA_FEATURES)]))
    assert extra["mean"] == pytest.approx(h[i][seen].mean())
    front = h[i][:, g // 2 :][seen[:, g // 2 :]]
    back = h[i][:, : g // 2][seen[:, : g // 2]]
    assert extra["front_mean"] == pytest.approx(front.mean() if front.size else 0.0)
    assert extra["front_minus_back"] == pytest.approx(
        (front.mean() if front.size else 0) - (back.mean() if back.size else 0)
    )
    strip = h[i][g // 4 : g - g // 4][seen[g // 4 : g - g // 4]]
    assert extra["strip_median"] == pytest.approx(np.median(strip))
    assert extra["log_max_count"] == pytest.approx(np.log1p(c[i].max()))
  assert np.isnan(f[0, k + baselines.EXTRA_FEATURES.index("strip_median")])


@pytest.mark.slow
def test_full_trees_learn_a_step_in_half_seen_patches_and_stop_on_the_validation_edges():
  rng = np.random.default_rng(6)
  n, g = 2000, 8

  def make(n):
    h = rng.normal(-0.5, 0.01, (n, g, g))
    y = rng.random(n) < 0.3
    for i in np.nonzero(y)[0]:
      h[i, :, g // 2 :] += 0.15
    c = (rng.random((n, g, g)) < 0.5).astype(np.float32)
    h = np.where(c > 0, h, 0.0)  # unseen cells read 0 m: only the mask tells them apart
    return EdgeBatch(
        h.astype(np.float32),
        c,
        y.astype(np.float32),
        np.zeros(n),
        np.zeros(n, np.int32),
        np.zeros(n, np.float32),
    )

  from sklearn.metrics import roc_auc_score

  tr, te = make(n), make(600)
  val = np.arange(0, n, 5)
  s = baselines.baseline_scores("tree_full", tr, te, seed=0, val=val)
  assert roc_auc_score(te.label, s) > 0.97
  with pytest.raises(ValueError, match="needs the validation edges"):
    baselines.baseline_scores("tree_full", tr, te)
  one = tr._replace(label=np.zeros(n, np.float32))
  with pytest.raises(ValueError, match="single class"):
    baselines.baseline_scores("tree_full", one, te, val=val)


def test_paired_bootstrap_of_two_scores_against_a_loop():
  from sklearn.metrics import roc_auc_score

  rng = np.random.default_rng(7)
  y = (rng.random(500) < 0.3).astype(float)
  a, b = rng.normal(y, 1.5), rng.normal(y, 0.8)  # b is the better score
  g = np.arange(500) // 10
  r = intervals.paired_bootstrap(y, a, b, g, n_boot=300, seed=1)
  assert r["delta_auc"] == pytest.approx(roc_auc_score(y, b) - roc_auc_score(y, a))
  assert 0 < r["delta_auc_ci"][0] < r["delta_auc"] < r["delta_auc_ci"][1]
  assert r["p_auc_not_above"] == 0.0 and r["groups"] == 50
  # the same draws for both scores: a loop over the draws with sklearn's weighted AUC
  rng2 = np.random.default_rng(1)
  draws = rng2.integers(0, 50, (300, 50))
  deltas = []
  for d in draws:
    w = np.bincount(d, minlength=50)[g].astype(float)
    deltas.append(roc_auc_score(y, b, sample_weight=w) - roc_auc_score(y, a, sample_weight=w))
  np.testing.assert_allclose(r["delta_auc_ci"], np.percentile(deltas, [2.5, 97.5]), rtol=1e-9)
  same = intervals.paired_bootstrap(y, a, a, g, n_boot=50)
  assert same["delta_auc"] == 0.0 and same["delta_auc_ci"] == [0.0, 0.0]
  with pytest.raises(ValueError, match="must be equal"):
    intervals.paired_bootstrap(y, a[:9], b, g)


def test_seed_summary():
  s = intervals.seed_summary([0.7, 0.8, 0.9])
  assert (s["mean"], s["std"], s["seeds"]) == pytest.approx((0.8, 0.1, 3)) and s["values"] == [
      0.7,
      0.8,
      0.9,
  ]
  assert (
      intervals.seed_summary([0.7])["std"] == 0.0 and intervals.seed_summary([None])["mean"] is None
  )


@pytest.mark.slow
def test_variant_selection_and_learning_curve_resume(tmp_path):
  from experiments.configs.selection import get_config
  from superedge_jax.classifier import selection

  c = get_config()
  c.models = "linear"
  c.data.n_train, c.data.n_test = 400, 200
  c.train.update(epochs=2, batch_size=32, seeds=2)
  variants = selection.parse_variants(
      "base;paper:spec.encoding=paper,spec.stats=false;aug:train.augment=mirror,train.dropout=0.1"
  )
  assert variants == {
      "base": {},
      "paper": {"spec.encoding": "paper", "spec.stats": "false"},
      "aug": {"train.augment": "mirror", "train.dropout": "0.1"},
  }
  res = selection.compare_variants(c, variants, tmp_path / "sel.json", log=lambda s: None)
  assert len(res["rows"]) == 6 and res["best"] in variants
  assert {r["variant"] for r in res["rows"] if r["changes"].get("train.dropout") == "0.1"} == {
      "aug"
  }
  assert all(0 <= r["val_auc"] <= 1 for r in res["rows"])
  again = selection.compare_variants(
      c, variants, tmp_path / "sel.json", log=lambda s: (_ for _ in ()).throw(AssertionError)
  )
  assert again["rows"] == res["rows"]  # nothing trained again
  for bad, msg in (
      ("x:train.nope=1", "unknown"),
      ("x:data.seed=1", "must be train"),
      ("x:train.seeds", "key=value"),
  ):
    with pytest.raises(ValueError, match=msg):
      selection.compare_variants(c, selection.parse_variants(bad), tmp_path / "bad.json")
  curve = selection.learning_curve(
      c, [100, 300], tmp_path / "curve.json", heights=("observed",), log=lambda s: None
  )
  assert len(curve["rows"]) == 2 * 2 * 2  # sizes x seeds x (model, tree)
  assert {(r["pool_edges"], r["test_edges"]) for r in curve["rows"]} == {(400, 200)}
  assert {r["edges"] for r in curve["rows"]} == {100, 300} and set(curve["trends"]) == {
      "observed/linear",
      "observed/tree",
  }
  t = selection.fit_trend([1000, 10000, 100000], [0.7, 0.75, 0.8])
  assert t["per_decade"] == pytest.approx(0.05) and t["predict"]["1000000"] == pytest.approx(0.85)


def test_subsample_rollouts_takes_whole_groups():
  from superedge_jax.classifier.selection import subsample_rollouts

  g = np.repeat(np.arange(50), np.arange(1, 51))
  idx = subsample_rollouts(g, 300, seed=1)
  assert len(idx) >= 300 and len(idx) - 300 < 50  # at most one group past the size
  for k in np.unique(g[idx]):  # every drawn group whole
    assert (g[idx] == k).sum() == (g == k).sum()
  assert len(subsample_rollouts(g, 10**6, seed=1)) == len(g)


def test_export_compact_copies_whole_rollouts_under_the_limit(tmp_path):
  import jax
  from superedge_jax.data import dataset
  from superedge_jax.data import synthetic

  b = jax.tree.map(np.asarray, synthetic.make_synthetic(jax.random.key(0), 2000))
  for i in range(2):
    part = jax.tree.map(lambda a: a[i * 1000 : (i + 1) * 1000], b)
    dataset.save_chunk(
        tmp_path / "src",
        i,
        part,
        rollout=np.arange(1000) // 7 + 1000 * i,
        heights_true=part.heights,
        rollout_outcomes=np.arange(6),
    )
  r = dataset.export_compact(tmp_path / "src", tmp_path / "dst", 0.3, 2)
  assert 0 < r["examples"] < 2000 and r["examples"] + r["examples_left_out"] == 2000
  assert all(Path(f).stat().st_size <= 0.3e6 for f in r["files"])
  src, dst = dataset.load_examples(tmp_path / "src"), dataset.load_examples(tmp_path / "dst")
  n = r["examples"]
  assert dst.heights.dtype == np.float16 and dst.counts.dtype == np.uint8
  np.testing.assert_allclose(dst.heights.astype(np.float32), src.heights[:n], atol=1e-3)
  np.testing.assert_array_equal(dst.counts, src.counts[:n])
  np.testing.assert_array_equal(dst.label, src.label[:n])
  roll = dataset.load_field(tmp_path / "dst", "rollout")
  assert (
      np.isin(dataset.load_field(tmp_path / "src", "rollout")[:n], roll).all()
      and roll.max() < roll[0] + n
  )
  with pytest.raises(ValueError, match="files must be"):
    dataset.export_compact(tmp_path / "src", tmp_path / "x", 0.3, 0)
