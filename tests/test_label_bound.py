"""The label-noise bound: the Bayes-bound AUC against a plain NumPy reference, leave-one-out
against scikit-learn, failure blame of a replay, and the replay study end to end (tiny)."""
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from sklearn.metrics import roc_auc_score

from superedge_jax.classifier import bound as BD
from superedge_jax.data.dataset import FELL, GOAL, STUCK
from superedge_jax.pipeline import label_bound as LB
from superedge_jax.rollout import replay as RP
from superedge_jax.rollout.env import EdgeRecord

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
  for p in (rng.integers(0, 9, 60) / 8.0, rng.uniform(size=40), np.array([0.0, 0.0, 1.0]),
            np.array([0.5, 0.5, 0.5, 0.5]), np.array([0.25, 0.25, 0.75, 0.0, 1.0])):
    assert BD.bayes_auc(p) == pytest.approx(_bayes_reference(p), abs=1e-5)
  assert BD.bayes_auc(np.array([0.0, 1.0])) == pytest.approx(1.0)  # deterministic labels: perfect ranking
  assert BD.bayes_auc(np.full(10, 0.3)) == pytest.approx(0.5)      # one probability for all: chance


def test_bayes_auc_rejects_bad_frequencies():
  for bad, msg in ((np.zeros(5), "all frequencies"), (np.ones(5), "all frequencies"), (np.array([0.5]), "at least 2"),
                   (np.array([0.2, 1.5]), r"\[0, 1\]"), (np.array([np.nan, 0.2]), r"\[0, 1\]")):
    with pytest.raises(ValueError, match=msg):
      BD.bayes_auc(bad)


def test_leave_one_out_and_sampled_auc_equal_scikit_learn_per_replay():
  rng = np.random.default_rng(1)
  p = rng.uniform(size=80)
  fails = (rng.uniform(size=(80, 8)) < p[:, None]).astype(np.uint8)
  fails[:, 3] = 0  # a replay without failures is left out
  ok = [j for j in range(8) if j != 3]
  rest = (fails.sum(1, keepdims=True) - fails) / 7.0
  ref = np.mean([roc_auc_score(fails[:, j], rest[:, j]) for j in ok])
  assert BD.loo_auc(fails) == pytest.approx(ref, abs=1e-5)
  s = rng.normal(size=80)
  assert BD.sampled_auc(fails, s) == pytest.approx(np.mean([roc_auc_score(fails[:, j], s) for j in ok]), abs=1e-5)
  with pytest.raises(ValueError, match="one class"):
    BD.loo_auc(np.zeros((5, 4)))
  with pytest.raises(ValueError, match="replays >= 2"):
    BD.loo_auc(np.zeros((5, 1)))
  # the summary: groups by look-ahead, undefined AUCs as None
  summ = BD.bound_summary(fails, np.arange(80) % 2)
  assert summ["edges"] == 80 and summ["replays"] == 8 and set(summ["by_lookahead"]) == {0, 1}
  assert summ["bayes_auc"] == pytest.approx(BD.bayes_auc(fails.mean(1)))
  assert BD.bound_summary(np.zeros((3, 4)))["bayes_auc"] is None


def _record():
  path = np.array([[0.0, 0.0], [2.0, 0.0], [4.0, 0.0], [6.0, 0.0]], np.float32)
  z = np.zeros(3, np.float32)
  return EdgeRecord(heights=np.zeros((3, 2, 2)), counts=np.zeros((3, 2, 2)), a=path[:3], b=path[1:], edge_id=np.arange(3),
                    n_points=z, distance=z, t_plan=z, rid=z, lookahead=np.arange(3), valid=np.array([True, True, True]),
                    evaluations=z, heights_true=np.zeros((3, 2, 2)))


def test_a_replay_failure_is_blamed_on_one_edge():
  rec = _record()
  blame = lambda o, xy: np.asarray(RP.failed_edges(rec, jnp.int32(o), jnp.array(xy), 0.4)).tolist()
  assert blame(FELL, [1.8, 0.1]) == [True, False, False]   # fell on the first edge
  assert blame(STUCK, [1.8, 0.1]) == [False, True, False]  # stuck in front of the second
  assert blame(FELL, [1.8, 1.0]) == [False, False, False]  # off every corridor
  assert blame(GOAL, [1.8, 0.0]) == [False, False, False]
  assert blame(FELL, [7.0, 0.0]) == [False, False, False]  # past the look-ahead
  rec = rec._replace(valid=np.array([True, False, False]))
  assert blame(STUCK, [1.8, 0.0]) == [True, False, False]  # the last valid edge


def test_replay_config_errors_name_the_key():
  with pytest.raises(ValueError, match="replay.replays"):
    RP.ReplayConfig(replays=1).validate()
  with pytest.raises(ValueError, match="rollout_timeout_s"):
    RP.ReplayConfig(steps=100).validate(0.02, 1.0)
  c = LB.get_config("tiny")
  c.warmups = "1,x"
  with pytest.raises(ValueError, match="config.warmups"):
    LB.validate(c)
  with pytest.raises(ValueError, match="config.preset"):
    LB.get_config("huge")


def test_replay_study_of_collapsing_robots_resumes(tmp_path):
  c = LB.get_config("tiny")
  c.out = str(tmp_path)
  c.warmups = "0"
  res = LB.run(c, policy=lambda obs: FOLD + 0 * obs[0], log=lambda s: None)
  d = np.load(tmp_path / "round_000.npz")
  fails = d["fails"]
  assert fails.shape[1] == 2 and fails.shape[0] == res["edges"] > 0
  assert d["heights"].shape == d["heights_true"].shape == (fails.shape[0], 16, 16)
  # every robot collapses where it stands: every replay fails, on the first edge of its plan
  first = d["lookahead"] == 0
  assert np.all(fails[first] == 1) and np.all(fails[~first] == 0)
  assert res["failure_rate"] == pytest.approx(fails.mean())
  before = (tmp_path / "round_000.npz").stat().st_mtime_ns
  again = LB.run(c, policy=lambda obs: jnp.nan * obs[0], log=lambda s: None)  # would differ if it ran
  assert (tmp_path / "round_000.npz").stat().st_mtime_ns == before and again["edges"] == res["edges"]


def test_the_report_table_and_the_checkpoints_it_scores(tmp_path):
  from superedge_jax.pipeline import report
  res = BD.bound_summary(np.array([[1, 1], [0, 0], [1, 0], [0, 0]]), np.array([0, 0, 1, 1]))
  res["classifiers"] = {"observed/cnn": {"all": 0.61, "0": 0.5, "1": None}}
  text = "\n".join(report._bound_section(json.loads(json.dumps(res))))
  assert "| Bayes bound, leave-one-out |" in text and "| observed/cnn | 0.610 | 0.500 | - |" in text
  c = LB.get_config("tiny")
  run = tmp_path / "run"
  (run / "studies" / "all" / "privileged" / "checkpoints").mkdir(parents=True)
  c.run = str(run)
  got = LB.checkpoint_folders(c)
  assert got["privileged"] == run / "studies" / "all" / "privileged" / "checkpoints"  # the run's own ceiling models
  assert LB.out_dir(c) == run / "bound"
  c.privileged_run = str(tmp_path / "other")
  assert LB.checkpoint_folders(c)["privileged"] == tmp_path / "other" / "studies" / "all" / "checkpoints"


def test_rounds_are_not_mixed_across_settings(tmp_path):
  c = LB.get_config("tiny")
  ccfg, warmups, rcfg = LB.validate(c)
  LB.check_settings(tmp_path, ccfg, warmups, rcfg, c)
  LB.check_settings(tmp_path, ccfg, [5], rcfg, c)  # more rounds, same settings
  with pytest.raises(ValueError, match="replay"):
    LB.check_settings(tmp_path, ccfg, warmups, RP.ReplayConfig(replays=4), c)
