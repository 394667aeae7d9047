"""The label-noise bound: the Bayes-bound AUC against a plain NumPy reference, leave-one-out
(with unlabelled entries) against scikit-learn, replay 0 against the collection's own chunk,
and the replay study end to end (tiny)."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from sklearn.metrics import roc_auc_score

from superedge_jax.classifier import bound
from superedge_studies import label_bound
from superedge_jax.rollout import loop
from superedge_jax.rollout import replay

# test_collect's fixture: its collector program, shared on one worker (conftest.SHARED)
from test_collect import standing  # noqa: F401 (the fixture)

FOLD = jnp.array([0, 1, -1, 0, 1, -1, 0, -1, 1, 0, -1, 1], jnp.float32) * 6.0  # belly-flop


def _bayes_reference(p):
  """Every ordered pair of distinct edges, one positive and one negative, in plain Python."""
  num = den = 0.0
  for i in range(len(p)):
    for j in range(len(p)):
      if i != j:
        w = p[i] * (1 - p[j])
        den += w
        num += w * (1.0 if p[i] > p[j] else 0.5 if p[i] == p[j] else 0.0)
  return num / den


def test_bayes_auc_equals_the_pairwise_reference_with_ties():
  rng = np.random.default_rng(0)
  for p in (
      rng.integers(0, 9, 60) / 8.0,
      rng.uniform(size=40),
      np.array([0.0, 0.0, 1.0]),
      np.array([0.5, 0.5, 0.5, 0.5]),
      np.array([0.25, 0.25, 0.75, 0.0, 1.0]),
  ):
    assert bound.bayes_auc(p) == pytest.approx(_bayes_reference(p), abs=1e-5)
  assert bound.bayes_auc(np.array([0.0, 1.0])) == pytest.approx(
      1.0
  )  # deterministic labels: perfect ranking
  assert bound.bayes_auc(np.full(10, 0.3)) == pytest.approx(0.5)  # one probability for all: chance


def test_bayes_auc_rejects_bad_frequencies():
  for bad, msg in (
      (np.zeros(5), "all frequencies"),
      (np.ones(5), "all frequencies"),
      (np.array([0.5]), "at least 2"),
      (np.array([0.2, 1.5]), r"\[0, 1\]"),
      (np.array([np.nan, 0.2]), r"\[0, 1\]"),
  ):
    with pytest.raises(ValueError, match=msg):
      bound.bayes_auc(bad)


def test_leave_one_out_and_sampled_auc_equal_scikit_learn_per_replay():
  rng = np.random.default_rng(1)
  p = rng.uniform(size=80)
  fails = (rng.uniform(size=(80, 8)) < p[:, None]).astype(np.uint8)
  fails[:, 3] = 0  # a replay without failures is left out
  ok = [j for j in range(8) if j != 3]
  rest = (fails.sum(1, keepdims=True) - fails) / 7.0
  ref = np.mean([roc_auc_score(fails[:, j], rest[:, j]) for j in ok])
  assert bound.loo_auc(fails) == pytest.approx(ref, abs=1e-5)
  s = rng.normal(size=80)
  assert bound.sampled_auc(fails, s) == pytest.approx(
      np.mean([roc_auc_score(fails[:, j], s) for j in ok]), abs=1e-5
  )
  with pytest.raises(ValueError, match="one class"):
    bound.loo_auc(np.zeros((5, 4)))
  with pytest.raises(ValueError, match="replays >= 2"):
    bound.loo_auc(np.zeros((5, 1)))
  # the summary: groups by look-ahead, undefined AUCs as None
  summ = bound.bound_summary(fails, np.arange(80) % 2)
  assert summ["edges"] == 80 and summ["replays"] == 8 and set(summ["by_lookahead"]) == {0, 1}
  assert summ["bayes_auc"] == pytest.approx(bound.bayes_auc(fails.mean(1)))
  assert bound.bound_summary(np.zeros((3, 4)))["bayes_auc"] is None


def test_unlabelled_entries_are_left_out_of_every_figure():
  rng = np.random.default_rng(2)
  p = rng.uniform(size=120)
  fails = (rng.uniform(size=(120, 5)) < p[:, None]).astype(np.uint8)
  kept = rng.uniform(size=(120, 5)) < 0.8
  la = rng.integers(0, 3, 120)
  s = rng.normal(size=120)
  loo, samp, prior = [], [], []
  for m in range(5):
    others = [j for j in range(5) if j != m]
    cnt = kept[:, others].sum(1)
    rest = (fails[:, others] * kept[:, others]).sum(1) / np.maximum(cnt, 1)
    sel = kept[:, m] & (cnt > 0)
    loo.append(roc_auc_score(fails[sel, m], rest[sel]))
    samp.append(roc_auc_score(fails[kept[:, m], m], s[kept[:, m]]))
    rate = {
        k: (fails[la == k][:, others] * kept[la == k][:, others]).sum()
        / kept[la == k][:, others].sum()
        for k in range(3)
    }
    prior.append(roc_auc_score(fails[kept[:, m], m], [rate[k] for k in la[kept[:, m]]]))
  assert bound.loo_auc(fails, kept) == pytest.approx(np.mean(loo), abs=1e-9)
  assert bound.sampled_auc(fails, s, kept) == pytest.approx(np.mean(samp), abs=1e-9)
  assert bound.lookahead_auc(fails, la, kept) == pytest.approx(np.mean(prior), abs=1e-9)
  freq = bound.frequencies(fails, kept)
  np.testing.assert_allclose(
      freq[kept.any(1)], [fails[i, kept[i]].mean() for i in np.flatnonzero(kept.any(1))]
  )
  assert bound.bound_summary(fails, la, kept)["bayes_auc"] == pytest.approx(
      bound.bayes_auc(freq[np.isfinite(freq)])
  )
  with pytest.raises(ValueError, match="kept must have the shape"):
    bound.loo_auc(fails, kept[:, :3])


def test_agreement_with_the_dataset_replay():
  y = np.array([[1, 1, 0], [1, 0, 1], [0, 0, 0], [0, 1, 0]])
  kept = np.array([[1, 1, 1], [1, 1, 1], [1, 1, 0], [0, 1, 1]], bool)
  ag = label_bound.agreement(y, kept)
  # replay 1 against 0: edges 0-2 kept by both, same on 0 and 2; replay 2: edges 0, 1, same on 1
  assert ag["same"] == pytest.approx((2 / 3 + 1 / 2) / 2)
  assert ag["positive"] == pytest.approx((1 / 2 + 1 / 2) / 2) and ag["negative"] == pytest.approx(
      (1 + 0) / 2
  )
  assert ag["kept_same"] == pytest.approx((3 / 4 + 2 / 4) / 2) and ag["dataset_positives"] == 2


@pytest.mark.slow
def test_replay_zero_is_the_collections_own_run(standing):  # noqa: F811
  env = standing.env
  key = jax.random.key(5)
  # reset under jit, as the collection does: its state is then placed as every jitted output
  # is, so that the replay program below compiles once for it and for s1
  s, _ = jax.jit(jax.vmap(env.reset, (0, None)))(jax.random.split(key, env.cfg.num_envs), 0)
  periods = replay.periods_to_timeout(env, 0)
  assert periods == 2 and replay.periods_to_timeout(env, 1) == 1  # 0.2 s periods, a 0.4 s timeout
  # the warm-up is traced: one program for every warm-up
  play = jax.jit(
      lambda x, k, w: replay.replay_round(env, x, k, replay.ReplayConfig(replays=3), periods, w)
  )
  rec, lab = play(s, jax.random.key(1), 0)
  edges, samples, rolls, _ = standing.run_chunk(key)  # the collector's own programs
  ref = standing.label(edges, samples, rolls)
  k = rec.valid.shape[1]
  np.testing.assert_array_equal(np.asarray(rec.a), np.asarray(edges.a[:, 0]))
  np.testing.assert_array_equal(np.asarray(rec.heights), np.asarray(edges.heights[:, 0]))
  for ours, theirs in (
      ("corridor", "label"),
      ("blame", "blame"),
      ("kept", "keep"),
      ("n_samples", "n_samples"),
  ):
    got = np.asarray(lab[ours])
    assert got.shape == rec.valid.shape + (3,)
    np.testing.assert_array_equal(
        got[..., 0], np.asarray(getattr(ref, theirs)[:, :k]).astype(got.dtype), err_msg=ours
    )
    # a standing robot ignores its observation noise: every replay is the same run
    np.testing.assert_array_equal(got[..., 1], got[..., 0], err_msg=ours)
  assert (
      np.asarray(lab["kept"]).any() and np.asarray(lab["corridor"])[np.asarray(lab["kept"])].any()
  )
  # a warm-up walked by the replays' copies together is the envs' own replan period
  s1 = jax.jit(lambda x: loop.replan_period(env, x)[0])(s)
  for a, b in zip(
      jax.tree.leaves(play(s, jax.random.key(2), 1)),
      jax.tree.leaves(play(s1, jax.random.key(2), 0)),
  ):
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
  keys = replay.replay_keys(s, jax.random.key(1), 3)
  assert jnp.all(jax.random.key_data(keys[0]) == jax.random.key_data(s.key))
  assert not jnp.array_equal(jax.random.key_data(keys[1]), jax.random.key_data(keys[2]))


def test_replay_config_errors_name_the_key():
  with pytest.raises(ValueError, match="replay.replays"):
    replay.ReplayConfig(replays=1).validate()
  with pytest.raises(ValueError, match="replay.periods"):
    replay.ReplayConfig(periods=-1).validate()
  c = label_bound.get_config("tiny")
  c.warmups = "1,x"
  with pytest.raises(ValueError, match="config.warmups"):
    label_bound.validate(c)
  with pytest.raises(ValueError, match="config.preset"):
    label_bound.get_config("huge")
  c = label_bound.get_config("tiny")
  c.replay.replays = 1
  with pytest.raises(ValueError, match="replay.replays"):
    label_bound.validate(c)


@pytest.mark.slow
def test_replay_study_of_collapsing_robots_resumes(tmp_path):
  c = label_bound.get_config("tiny")
  c.out = str(tmp_path)
  c.warmups = "0"
  res = label_bound.run(c, policy=lambda obs: FOLD + 0 * obs[0], log=lambda s: None)
  d = np.load(tmp_path / "round_000.npz")
  kept, corridor, blame = d["kept"], d["corridor"], d["blame"]
  assert kept.shape == corridor.shape == blame.shape and kept.shape[1] == 2
  assert d["heights"].shape == d["heights_true"].shape == (kept.shape[0], 16, 16)
  # every robot collapses where it stands, on the first edge of its plan: that edge is kept and
  # failed in every replay, by both labels; the blame label names no other edge
  first = d["lookahead"] == 0
  assert (
      first.any()
      and np.all(kept[first])
      and np.all(corridor[first] == 1)
      and np.all(blame[first] == 1)
  )
  assert np.all(blame[~first] == 0)
  assert res["edges"] == int((kept.sum(1) >= 2).sum()) and res["edges_planned"] == len(kept)
  assert res["labels"]["blame"]["agreement"]["same"] == pytest.approx(1.0)
  before = (tmp_path / "round_000.npz").stat().st_mtime_ns
  again = label_bound.run(
      c, policy=lambda obs: jnp.nan * obs[0], log=lambda s: None
  )  # would differ if it ran
  assert (tmp_path / "round_000.npz").stat().st_mtime_ns == before and again["edges"] == res[
      "edges"
  ]


def test_the_report_table_and_the_checkpoints_it_scores(tmp_path):
  from superedge_jax.pipeline import report

  one = bound.bound_summary(np.array([[1, 1], [0, 0], [1, 0], [0, 0]]), np.array([0, 0, 1, 1]))
  one["classifiers"] = {"observed/cnn": {"all": 0.61, "0": 0.5, "1": None}}
  one["lookahead_prior"] = {"all": 0.55, "0": None, "1": None}
  one["agreement"] = label_bound.agreement(
      np.array([[1, 1], [0, 0], [1, 0], [0, 0]]), np.ones((4, 2), bool)
  )
  res = {"edges": 4, "edges_planned": 5, "replays": 2, "labels": {"corridor": one}}
  text = "\n".join(report._bound_section(json.loads(json.dumps(res))))
  assert "| Bayes bound, leave-one-out |" in text and "| observed/cnn | 0.610 | 0.500 | - |" in text
  assert (
      "| look-ahead prior | 0.550 | - | - |" in text
      and "Label `corridor`: a replay repeats" in text
  )
  c = label_bound.get_config("tiny")
  run = tmp_path / "run"
  (run / "studies" / "all" / "privileged" / "checkpoints").mkdir(parents=True)
  c.run = str(run)
  got = label_bound.checkpoint_folders(c)
  assert (
      got["privileged"] == run / "studies" / "all" / "privileged" / "checkpoints"
  )  # the run's own ceiling models
  assert label_bound.out_dir(c) == run / "bound"
  c.privileged_run = str(tmp_path / "other")
  assert (
      label_bound.checkpoint_folders(c)["privileged"]
      == tmp_path / "other" / "studies" / "all" / "checkpoints"
  )


def test_rounds_are_not_mixed_across_settings(tmp_path):
  c = label_bound.get_config("tiny")
  ccfg, warmups, rcfg = label_bound.validate(c)
  label_bound.check_settings(tmp_path, ccfg, warmups, rcfg, c)
  label_bound.check_settings(tmp_path, ccfg, [5], rcfg, c)  # more rounds, same settings
  with pytest.raises(ValueError, match="replay"):
    label_bound.check_settings(tmp_path, ccfg, warmups, replay.ReplayConfig(replays=5), c)
