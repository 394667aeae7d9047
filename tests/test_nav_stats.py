"""Paired statistics of navigation outcomes, and pooling navigate runs of several seeds."""

import json

import numpy as np
import pytest
from scipy import stats

from superedge_jax.navigation import pool as nav_pool
from superedge_jax.navigation import records
from superedge_jax.navigation.pool import pool
from superedge_jax.rollout import collect
from superedge_jax.navigation import stats as navigation_stats


@pytest.mark.parametrize("k,n", [(0, 10), (3, 10), (10, 10), (17, 64), (41, 128)])
def test_wilson_interval_matches_scipy(k, n):
  ref = stats.binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
  np.testing.assert_allclose(navigation_stats.wilson_interval(k, n), (ref.low, ref.high), atol=1e-6)


def test_mcnemar_exact_matches_scipys_binomial_test():
  rng = np.random.default_rng(3)
  for _ in range(5):
    a, b = rng.random(80) < 0.4, rng.random(80) < 0.2
    m = navigation_stats.mcnemar_exact(a, b)
    assert (m["only_first"], m["only_second"]) == (int((a & ~b).sum()), int((~a & b).sum()))
    ref = stats.binomtest(m["only_first"], m["only_first"] + m["only_second"], 0.5).pvalue
    assert m["p_value"] == pytest.approx(ref, rel=1e-9)
  assert (
      navigation_stats.mcnemar_exact([True, False], [True, False])["p_value"] == 1.0
  )  # no discordant pair


def test_paired_bootstrap_ratio():
  a = np.array([1, 1, 1, 1, 0, 0, 0, 0, 1, 1], bool)
  b = np.array([1, 0, 0, 0, 0, 0, 0, 0, 1, 0], bool)
  r = navigation_stats.paired_bootstrap_ratio(a, b, seed=1, n_boot=2000)
  assert r["ratio"] == pytest.approx(2 / 6)
  assert r["low"] <= r["ratio"] <= r["high"] and 0 <= r["low"] and r["high"] <= 1  # b only where a
  assert r == navigation_stats.paired_bootstrap_ratio(
      a, b, seed=1, n_boot=2000
  )  # the seed fixes it
  none = navigation_stats.paired_bootstrap_ratio(np.zeros(4, bool), np.ones(4, bool), n_boot=10)
  assert none["ratio"] is None and none["undefined_resamples"] == 10


def test_bad_inputs_name_the_values():
  with pytest.raises(ValueError, match="k=5, n=4"):
    navigation_stats.wilson_interval(5, 4)
  with pytest.raises(ValueError, match="3 and 2"):
    navigation_stats.mcnemar_exact([1, 0, 1], [1, 0])
  with pytest.raises(ValueError, match="n_boot"):
    navigation_stats.paired_bootstrap_ratio([1], [1], n_boot=0)


def _run(d, seed, naive, superedge, chunks=1, **extra):
  """A navigate resume folder with hand-made per-env outcomes, in ``chunks`` env chunks."""
  d.mkdir()
  cfg = {
      "terrain": "nav_test",
      "envs": len(naive),
      "replans": 60,
      "seed": seed,
      "env_chunks": chunks,
      **extra,
  }
  own = {
      "classifier": "c",
      "cost_offset": 0.0,
      "cost_scale": 0.0,
      "risk_weight": 20.0,
      "block_threshold": 0.5,
  }
  for name, out, more in (("naive", naive, {}), ("superedge", superedge, own)):
    for c, part in enumerate(np.array_split(np.asarray(out), chunks)):
      rec = {
          "outcome": part.tolist(),
          "end_time": [10.0] * part.size,
          "walked": [5.0] * part.size,
          "evaluations_sum": 30.0 * part.size,
          "evaluations_count": part.size,
          "wall_s": 1.0,
      }
      (d / f"{name}.{c}.json").write_text(json.dumps({"config": {**cfg, **more}, "result": rec}))
  return d


G, F, S, T = collect.GOAL, collect.FELL, collect.STUCK, collect.TIMEOUT


def test_pool_counts_and_pairs_over_seeds(tmp_path):
  r0 = _run(tmp_path / "s0", 0, [F, F, G, S], [G, T, G, S])
  r1 = _run(tmp_path / "s1", 1, [F, G, F, F, S, G], [F, G, G, T, S, G], chunks=2)
  res = nav_pool.pool([r0, r1], "superedge", n_boot=200)
  nv, se = res["summary"]["naive"], res["summary"]["superedge"]
  assert nv["rollouts"] == se["rollouts"] == 10 and res["seeds"] == [0, 1]
  assert nv["fall_rate"] == pytest.approx(5 / 10) and se["fall_rate"] == pytest.approx(1 / 10)
  assert nv["success_rate"] == pytest.approx(3 / 10) and se["success_rate"] == pytest.approx(5 / 10)
  assert res["fall_ratio"]["ratio"] == pytest.approx(0.2)
  assert (res["fall_mcnemar"]["only_first"], res["fall_mcnemar"]["only_second"]) == (4, 0)
  assert (res["success_mcnemar"]["only_first"], res["success_mcnemar"]["only_second"]) == (0, 2)
  assert nv["fall_interval"] == navigation_stats.wilson_interval(5, 10)
  # as experiments/nav_pool.py runs it: its config, the report lines, the JSON
  c = nav_pool.get_config()
  c.runs, c.boot, c.out = f"{r0},{r1}", 200, str(tmp_path / "pooled.json")
  lines = []
  assert nav_pool.pool_config(c, log=lines.append) == res
  assert (
      lines[0] == "2 runs (seeds [0, 1]), 10 paired rollouts"
      and "fall ratio superedge/naive 0.20" in lines[3]
  )
  assert json.loads((tmp_path / "pooled.json").read_text())["fall_ratio"]["ratio"] == pytest.approx(
      0.2
  )
  c.runs = ""
  with pytest.raises(ValueError, match="config.runs"):
    nav_pool.pool_config(c)


def test_pool_refuses_runs_that_are_not_independent_seeds_of_one_setting(tmp_path):
  r0 = _run(tmp_path / "a", 0, [F, G], [G, G])
  with pytest.raises(ValueError, match="both seed 0"):
    nav_pool.pool([r0, _run(tmp_path / "b", 0, [F, G], [G, G])], "superedge")
  with pytest.raises(ValueError, match="more than the seed and env count"):
    nav_pool.pool([r0, _run(tmp_path / "c", 1, [F, G], [G, G], replans=30)], "superedge")
  with pytest.raises(FileNotFoundError, match="superedge_w4"):
    nav_pool.pool([r0], "superedge_w4")
  part = _run(tmp_path / "d", 2, [F, G, G, G], [G, G, G, G], chunks=2)
  (part / "superedge.1.json").unlink()
  with pytest.raises(ValueError, match="1 of its 2 env chunks"):
    nav_pool.pool([part], "superedge")


def test_pool_pairs_two_superedge_runs_across_folders(tmp_path):
  # the same seeds' rollouts with two classifiers: each folder's "superedge", one the baseline
  a0, a1 = _run(tmp_path / "a0", 0, [F, F, G], [F, G, G]), _run(tmp_path / "a1", 1, [F, G], [F, S])
  b0, b1 = _run(tmp_path / "b0", 0, [F, F, G], [G, G, G]), _run(tmp_path / "b1", 1, [F, G], [G, G])
  res = nav_pool.pool(
      [b0, b1], "superedge", baseline="superedge", baseline_runs=[a0, a1], n_boot=200
  )
  assert res["baseline"] == "superedge (baseline)" and res["seeds"] == [0, 1]
  base, plan = res["summary"]["superedge (baseline)"], res["summary"]["superedge"]
  assert base["fall_rate"] == pytest.approx(2 / 5) and plan["fall_rate"] == pytest.approx(0.0)
  assert (res["fall_mcnemar"]["only_first"], res["fall_mcnemar"]["only_second"]) == (2, 0)
  assert (res["success_mcnemar"]["only_first"], res["success_mcnemar"]["only_second"]) == (0, 3)
  # the same as pooling each folder's naive against it: naive is read from --runs by default
  assert nav_pool.pool([b0, b1], "superedge", n_boot=200)["summary"]["naive"][
      "fall_rate"
  ] == pytest.approx(3 / 5)
  with pytest.raises(ValueError, match="1 baseline run folders for 2 run folders"):
    nav_pool.pool([b0, b1], "superedge", baseline="superedge", baseline_runs=[a0])
  with pytest.raises(ValueError, match="same folders: give --baseline_runs"):
    nav_pool.pool([b0], "superedge", baseline="superedge")
  with pytest.raises(ValueError, match="different settings"):  # seed 1 against seed 0: not paired
    nav_pool.pool([b0], "superedge", baseline="superedge", baseline_runs=[a1])


def test_pool_matches_planner_names_exactly(tmp_path):
  # superedge_w1.5 extends superedge_w1's name: its records must not be read as superedge_w1's
  d = _run(tmp_path / "w", 0, [F, G, G], [G, G, F])
  for f in list(d.glob("superedge.*.json")):
    f.rename(d / f.name.replace("superedge", "superedge_w1"))
  (d / "superedge_w1.5.0.json").write_text((d / "superedge_w1.0.json").read_text())
  (d / "superedge_w1.5.1.json").write_text((d / "superedge_w1.0.json").read_text())
  res = pool([d], "superedge_w1", n_boot=50)
  assert res["summary"]["superedge_w1"]["rollouts"] == 3
  with pytest.raises(ValueError, match="env chunks"):
    pool(
        [d], "superedge_w1.5"
    )  # chunks 0 and 1 of a one-chunk run: refused, not pooled with superedge_w1's


def test_paired_time_and_length_over_the_rollouts_both_finished():
  rng = np.random.default_rng(5)
  oa, ob = rng.choice([G, F, T], 40), rng.choice([G, F, S], 40)
  ta, tb, wa, wb = (rng.uniform(5, 60, 40) for _ in range(4))
  rec = lambda o, t, w, sl: {
      "outcome": o[sl].tolist(),
      "end_time": t[sl].tolist(),
      "walked": w[sl].tolist(),
  }
  res = records.paired_goal_stats(
      [rec(oa, ta, wa, slice(0, 15)), rec(oa, ta, wa, slice(15, 40))],
      [rec(ob, tb, wb, slice(0, 40))],
  )
  both = (oa == G) & (ob == G)
  assert res["both_reached_goal"] == both.sum() > 0
  assert res["time_to_goal_s"]["first"] == pytest.approx(ta[both].mean())
  assert res["path_length_m"]["difference"] == pytest.approx((wb[both] - wa[both]).mean())
  none = records.paired_goal_stats(
      [rec(np.full(3, F), ta, wa, slice(0, 3))], [rec(np.full(3, G), tb, wb, slice(0, 3))]
  )
  assert none == {"both_reached_goal": 0, "time_to_goal_s": None, "path_length_m": None}
  with pytest.raises(ValueError, match="not paired"):
    records.paired_goal_stats([rec(oa, ta, wa, slice(0, 3))], [rec(ob, tb, wb, slice(0, 4))])


def test_pool_across_classifiers_only_when_asked(tmp_path):
  r0 = _run(tmp_path / "a", 0, [F, G], [G, G])
  r1 = _run(tmp_path / "b", 1, [F, F], [G, F])
  cfg = json.loads((r1 / "superedge.0.json").read_text())
  cfg["config"]["classifier"] = "other_seed"
  (r1 / "superedge.0.json").write_text(json.dumps(cfg))
  with pytest.raises(ValueError, match="more than the seed and env count:"):
    pool([r0, r1], "superedge")
  res = pool([r0, r1], "superedge", vary=("classifier",), n_boot=50)
  assert res["summary"]["superedge"]["fall_rate"] == pytest.approx(1 / 4)


def test_route_stats_count_route_changes_turn_backs_and_progress():
  from types import SimpleNamespace
  # one env, 5 replans, K = 2: progress (0->1 then 1->2), a route change (to 7), a turn back, then ended
  eid = np.array([[[0, 1], [1, 2], [7, 8], [9, 3], [0, 0]]])
  a = np.array(
      [[[0, 0], [1, 0]], [[1, 0], [2, 0]], [[1, 0], [1, 1]], [[1, 1], [1, 0]], [[0, 0], [0, 0]]],
      float,
  )[None]
  b = np.array(
      [[[1, 0], [2, 0]], [[2, 0], [3, 0]], [[1, 1], [1, 2]], [[1, 0], [0, 0]], [[0, 0], [0, 0]]],
      float,
  )[None]
  valid = np.array([[[True, True]] * 4 + [[False, False]]])
  n_points = np.array(
      [[[50, 50], [50, 50], [50, 50], [3, 50], [0, 0]]]
  )  # the turn back onto an unobserved edge
  edges = SimpleNamespace(
      edge_id=eid, a=a, b=b, valid=valid, rid=np.zeros((1, 5, 2), int), n_points=n_points
  )
  t = np.arange(
      1, 41, dtype=float
  )  # one sample a second; the robot walks from x = 10 to 0, the goal at x = -5
  xy = np.stack([np.linspace(10, 0, 40), np.zeros(40)], 1)[None]
  samples = SimpleNamespace(
      valid=np.ones((1, 40), bool), rid=np.zeros((1, 40), int), time=t[None], xy=xy
  )
  rolls = SimpleNamespace(goal_xy=np.array([[[-5.0, 0.0], [0.0, 0.0]]]))
  r = records.route_stats(edges, samples, rolls, window_s=20.0)
  assert r["route_changes"] == [2] and r["turn_backs"] == [1]
  assert r["turn_backs_unobserved"] == [1] and r["first_unobserved"] == [1]
  assert records.route_stats(edges, samples, rolls, min_points=3)["turn_backs_unobserved"] == [0]
  assert r["goal_distance"][0] == pytest.approx(5.0)
  step = 10 / 39
  assert r["progress_last"][0] == pytest.approx(20 * step)  # samples at t = 20 .. 40
  out = np.array([collect.GOAL])
  s = records.caution_summary([r], out)["route"]
  assert s["reached"]["rollouts"] == 1 and s["reached"]["route_changes"] == 2.0
  assert s["still_walking"] == {
      "rollouts": 0,
      "route_changes": None,
      "turn_backs": None,
      **{f"turn_backs_{c}": None for c in records.CAUSES},
      "goal_distance": None,
      "progress_last": None,
      "turn_backs_unobserved": None,
      "first_unobserved": None,
  }
  assert r["turn_backs_elsewhere"] == [1]  # the SimpleNamespace holds no planner records


def test_turn_back_causes_from_the_planners_records():
  """Four turn-backs, one of each cause, told apart by the left edge's points and p."""
  from types import SimpleNamespace

  back = np.array([[True, True, True, True, False]])  # replans 1..5 against the one before
  # the first edge's points at each replan (the route that is left at the next one)
  n_points = np.array([[50, 50, 50, 50, 50, 50]])[..., None]
  # at replan r: the left edge's points now, its p now; the p held for the first edge
  left_points = np.array([[-1, 3, 50, 50, 50, 50]])[..., None]  # replan 1: its points are gone
  left_p = np.array([[np.nan, 0.9, 0.7, 0.35, 0.2, 0.2]])[..., None]
  p_held = np.array([[0.1, 0.1, 0.1, 0.1, 0.2, 0.2]])[..., None]
  edges = SimpleNamespace(n_points=n_points, left_points=left_points, left_p=left_p, p_held=p_held)
  c = records.turn_back_causes(edges, back, 10, 0.5, 0.1)
  # replan 1 lost its points (before its p of 0.9 counts), 2 blocked, 3 riskier (0.35 > 0.1 + 0.1),
  # 4 elsewhere (0.2 is no rise over 0.1 + 0.1)
  assert c["lost_points"].tolist() == [[True, False, False, False, False]]
  assert c["blocked"].tolist() == [[False, True, False, False, False]]
  assert c["riskier"].tolist() == [[False, False, True, False, False]]
  assert c["elsewhere"].tolist() == [[False, False, False, True, False]]
  assert sum(v.sum() for v in c.values()) == back.sum()  # each turn-back exactly once
  # a planner that keeps no p: all but the lost points land elsewhere
  plain = SimpleNamespace(n_points=n_points, left_points=left_points)
  c = records.turn_back_causes(plain, back, 10, 0.5, 0.1)
  assert c["lost_points"].sum() == 1 and c["elsewhere"].sum() == 3
