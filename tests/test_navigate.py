"""SuperEdge as lazy edge evaluator: routes around what a classifier marks unsafe, and
evaluates far fewer edges than the graph holds, alone and inside the collection loop."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from superedge_jax.rollout import collect
from superedge_jax.perception import edges as perception_edges
from superedge_jax.planning import graph as planning_graph
from superedge_jax.planning import risk
from superedge_jax.planning import planner
from superedge_jax.rollout import env

BOX = (-0.6, 0.6, -1.2, 1.2)  # x0, x1, y0, y1 of a 0.5 m tall block between start and goal
CELL = 0.05


def _tall_patch_model():
  """Hand-made classifier: an edge is unsafe (p = 1) if its observed region rises 0.25 m."""

  def predict(h, c, d):
    return (jnp.max(jnp.where(c > 0, h, -jnp.inf), axis=(1, 2)) > 0.25).astype(jnp.float32)

  return risk.fixed_edge_model(predict)


def _world_points():
  xs = np.arange(-4, 4, CELL) + CELL / 2
  X, Y = np.meshgrid(xs, xs)
  Z = np.where((X > BOX[0]) & (X < BOX[1]) & (Y > BOX[2]) & (Y < BOX[3]), 0.5, 0.0)
  return jnp.asarray(np.stack([X.ravel(), Y.ravel(), Z.ravel()], 1), jnp.float32)


def _crosses_box(a, b, n=200):
  t = np.linspace(0, 1, n)[:, None]
  p = a + t * (b - a)
  return np.any((p[:, 0] > BOX[0]) & (p[:, 0] < BOX[1]) & (p[:, 1] > BOX[2]) & (p[:, 1] < BOX[3]))


@pytest.fixture(scope="module")
def graph():
  return planning_graph.build_graph(4.0, planning_graph.GraphConfig(num_nodes=200, k=8))


def test_superedge_routes_around_the_obstacle_naive_goes_through(graph):
  pts = _world_points()
  valid = jnp.ones(pts.shape[0], bool)
  nodes = np.asarray(graph.nodes)
  start = int(np.argmin(np.linalg.norm(nodes - [-3.0, 0.0], axis=1)))
  goal = int(np.argmin(np.linalg.norm(nodes - [3.0, 0.0], axis=1)))
  ecfg = perception_edges.EdgeConfig(half_side=0.5, grid=16)
  naive = planner.astar(graph, start, goal, graph.edge_length)
  res = jax.jit(
      lambda: risk.superedge_plan(
          graph,
          pts,
          valid,
          jnp.asarray(nodes[start]),
          0.0,
          start,
          goal,
          _tall_patch_model(),
          ecfg,
          risk.NavConfig(),
      )
  )()
  assert bool(naive.found) and bool(res.plan.found)

  def segments(p):
    path = [int(i) for i in np.asarray(p.nodes) if i >= 0]
    return [(nodes[i], nodes[j]) for i, j in zip(path[:-1], path[1:])]

  assert any(_crosses_box(a, b) for a, b in segments(naive))
  assert not any(_crosses_box(a, b) for a, b in segments(res.plan))
  assert float(res.plan.cost) > float(naive.cost)  # the detour is longer
  assert 0 < int(res.evaluations) < graph.num_edges // 4  # lazy: a small share of the graph


def test_unobserved_edges_keep_their_optimistic_cost():
  p = jnp.array([0.9, 0.9, 0.1])
  length = jnp.array([1.0, 1.0, 1.0])
  c = risk.edge_costs(
      p, length, jnp.array([True, False, True]), risk.NavConfig(risk_weight=4.0, block_cost=100.0)
  )
  np.testing.assert_allclose(np.asarray(c), [105.0, 1.0, 1.4], rtol=1e-6)
  with pytest.raises(ValueError, match="block_threshold"):
    risk.NavConfig(block_threshold=0.0).validate()
  # an unobserved edge costed at a prior p instead of its length
  prior = risk.NavConfig(risk_weight=4.0, block_cost=100.0, unobserved_p=0.25).validate()
  c = risk.edge_costs(p, length, jnp.array([True, False, True]), prior)
  np.testing.assert_allclose(np.asarray(c), [105.0, 2.0, 1.4], rtol=1e-6)
  with pytest.raises(ValueError, match=r"unobserved_p must be in \[0, block_threshold"):
    risk.NavConfig(unobserved_p=0.6).validate()
  # a regression's cost: its excess over cost_offset in units of cost_scale takes p's place
  reg = risk.NavConfig(
      risk_weight=4.0, block_cost=100.0, cost_offset=50.0, cost_scale=100.0, block_threshold=2.0
  )
  c = risk.edge_costs(
      jnp.array([20.0, 150.0, 400.0, 400.0]),
      jnp.array([2.0, 1.0, 1.0, 1.0]),
      jnp.array([True, True, True, False]),
      reg.validate(),
  )
  np.testing.assert_allclose(np.asarray(c), [2.0, 5.0, 105.0, 1.0], rtol=1e-6)
  with pytest.raises(ValueError, match="<= 1 for a probability model"):
    risk.NavConfig(block_threshold=2.0).validate()
  with pytest.raises(ValueError, match="cost_scale"):
    risk.NavConfig(cost_scale=-1.0).validate()


def _linear_bundles(grid):
  """Two parameter bundles of one linear classifier config: random weights, and the same with
  a bias that makes every edge risky."""
  from superedge_jax.classifier import calibration
  from superedge_jax.classifier import checkpoints as classifier_checkpoints
  from superedge_jax.classifier import encoding as classifier_encoding
  from superedge_jax.classifier import train

  tcfg = train.TrainConfig(model="linear")
  ch, na = classifier_encoding.input_dims(tcfg.spec)
  params = train.build_model(tcfg).init(
      jax.random.key(3), jnp.zeros((1, grid, grid, ch)), jnp.zeros((1, na))
  )["params"]
  platt = calibration.Platt(jnp.float32(1.0), jnp.float32(0.0))
  risky = jax.tree.map(lambda x: x, params)
  risky["Dense_0"]["bias"] = risky["Dense_0"]["bias"] + 8.0
  return tcfg, {"params": params, "platt": platt}, {"params": risky, "platt": platt}


@pytest.mark.slow
def test_one_compiled_superedge_rollout_serves_every_checkpoint():
  import test_collect  # pytest puts tests/ on sys.path
  from superedge_jax.classifier import checkpoints as classifier_checkpoints
  from superedge_jax.classifier import train
  from superedge_jax.navigation import edge_model

  cfg = dataclasses.replace(test_collect.CFG, rollout_timeout_s=0.3)
  tcfg, a, b = _linear_bundles(cfg.edges.grid)
  model = edge_model.apply_edge_model(tcfg)
  nav = risk.NavConfig(min_points=0, risk_weight=20.0)
  col = collect.make_collector(
      test_collect._stand,
      cfg,
      test_collect.DIST,
      planner=risk.superedge_planner(model, cfg.edges, nav),
      planner_params=a,
  )
  key = jax.random.key(2)
  edges, samples, rolls, _ = col.run_chunk_with(key, a)
  other, _, _, _ = col.run_chunk_with(key, b)
  assert col.run_chunk_with._cache_size() == 1  # two checkpoints, one compiled program
  ev = np.asarray(edges.evaluations)[..., 0]  # (envs, replans)
  valid = np.asarray(edges.valid)[..., 0]
  assert ev[valid].min() > 0 and ev.max() < col.graph.num_edges
  assert np.asarray(rolls.end_time).max() > 0
  assert not np.array_equal(
      np.asarray(other.evaluations), np.asarray(edges.evaluations)
  )  # the params matter
  # the same as a collector whose classifier weights are constants of its program
  fixed = edge_model.classifier_edge_model(
      lambda batch: classifier_checkpoints.classifier_apply(tcfg)(a, batch)
  )
  alone = collect.make_collector(
      test_collect._stand,
      cfg,
      test_collect.DIST,
      planner=risk.superedge_planner(fixed, cfg.edges, nav),
  )
  ref, _, ref_rolls, _ = alone.run_chunk(key)
  for name in ("a", "b", "valid", "evaluations", "edge_id"):
    np.testing.assert_array_equal(
        np.asarray(getattr(edges, name)), np.asarray(getattr(ref, name)), err_msg=name
    )
  np.testing.assert_array_equal(np.asarray(rolls.outcome), np.asarray(ref_rolls.outcome))


def test_navigation_results_resume_per_planner(tmp_path):
  from superedge_jax.navigation.resume import resumable_results

  calls = []

  def run(name):
    calls.append(name)
    if name == "superedge" and len(calls) == 2:
      raise KeyboardInterrupt  # the run is killed while the second planner runs
    return {"success_rate": 0.5 if name == "naive" else 0.75}

  cfg = {"envs": 4, "seed": 0}
  with pytest.raises(KeyboardInterrupt):
    resumable_results(["naive", "superedge"], run, tmp_path, cfg)
  assert (tmp_path / "naive.json").exists() and not (tmp_path / "superedge.json").exists()
  rows = resumable_results(["naive", "superedge"], run, tmp_path, cfg)
  assert calls == ["naive", "superedge", "superedge"]  # naive was not run again
  assert rows == {"naive": {"success_rate": 0.5}, "superedge": {"success_rate": 0.75}}
  with pytest.raises(ValueError, match="another config"):
    resumable_results(["naive"], run, tmp_path, {"envs": 8, "seed": 0})
  # another resume folder takes the shared (naive) result from this one, under the same config only
  notes, naive_only = [], lambda name: name == "naive"
  rows = resumable_results(
      ["naive", "superedge"], run, tmp_path / "b", cfg, [tmp_path], naive_only, notes.append
  )
  assert calls == ["naive", "superedge", "superedge", "superedge"] and rows["naive"] == {
      "success_rate": 0.5
  }
  assert (tmp_path / "b" / "naive.json").exists() and "taken from" in notes[0]
  resumable_results(
      ["naive"], run, tmp_path / "c", {"envs": 8, "seed": 0}, [tmp_path], naive_only, notes.append
  )
  assert calls[-1] == "naive" and "another config; not taken" in notes[-1]
  # a record whose other outputs are missing (complete false) runs again, a shared one too;
  # one under another config still raises
  n = len(calls)
  resumable_results(
      ["naive", "superedge"], run, tmp_path, cfg, complete=lambda name: name != "superedge"
  )
  resumable_results(
      ["naive"],
      run,
      tmp_path / "d",
      cfg,
      [tmp_path],
      naive_only,
      notes.append,
      complete=lambda _: False,
  )
  assert calls[n:] == ["superedge", "naive"] and "no outputs to take along; not taken" in notes[-1]
  # ... unless adopt brings them over from the folder it is taken from
  seen = []
  rows = resumable_results(
      ["naive"],
      run,
      tmp_path / "e",
      cfg,
      [tmp_path],
      naive_only,
      notes.append,
      complete=lambda _: False,
      adopt=lambda name, d: seen.append((name, d)) or True,
  )
  assert (
      calls[n:] == ["superedge", "naive"]
      and seen == [("naive", tmp_path)]
      and rows["naive"] == {"success_rate": 0.5}
  )
  resumable_results(
      ["naive"],
      run,
      tmp_path / "f",
      cfg,
      [tmp_path],
      naive_only,
      notes.append,
      complete=lambda _: False,
      adopt=lambda name, d: False,
  )
  assert calls[-1] == "naive" and len(calls) == n + 3
  with pytest.raises(ValueError, match="another config"):
    resumable_results(["naive"], run, tmp_path, {"envs": 8, "seed": 0}, complete=lambda _: False)
  (tmp_path / "naive.json").write_text("{not json")
  with pytest.raises(ValueError, match="naive.json"):
    resumable_results(["naive"], run, tmp_path, cfg)


def test_navigation_weight_sweep_resumes_each_planner_under_its_own_config(tmp_path):
  from superedge_jax.navigation.resume import resumable_results

  calls = []

  def run(name):
    calls.append(name)
    return {"n": len(calls)}

  def config(w):  # the naive planner's results do not depend on the risk weight
    return lambda name: {"envs": 4} if name == "naive" else {"envs": 4, "risk_weight": w}

  resumable_results(["naive", "superedge_w4"], run, tmp_path, config(4.0))
  rows = resumable_results(["naive", "superedge_w4", "superedge_w20"], run, tmp_path, config(4.0))
  assert calls == ["naive", "superedge_w4", "superedge_w20"] and rows["superedge_w20"] == {"n": 3}
  with pytest.raises(ValueError, match="superedge_w4.json"):
    resumable_results(["naive", "superedge_w4"], run, tmp_path, config(8.0))
  with pytest.raises(ValueError, match="risk_weight"):
    _nav(risk_weight="4,x")
  with pytest.raises(ValueError, match="risk_weight"):
    _nav(risk_weight="-1")
  with pytest.raises(ValueError, match="block_threshold='0.5,y'"):
    _nav(block_threshold="0.5,y")
  with pytest.raises(ValueError, match="block_threshold"):
    _nav(risk_weight="4,20", block_threshold="0.5,0")
  with pytest.raises(ValueError, match="hysteresis"):
    _nav(hysteresis="0,1")


def test_navigation_summary_of_env_chunks_equals_one_chunk():
  from superedge_jax.navigation.records import summarize

  rng = np.random.default_rng(0)
  out = rng.integers(0, len(collect.OUTCOMES), 12)
  t, w = rng.uniform(1, 60, 12), rng.uniform(0, 12, 12)

  def rec(sl, ev_sum, ev_n):
    return {
        "outcome": out[sl].tolist(),
        "end_time": t[sl].tolist(),
        "walked": w[sl].tolist(),
        "evaluations_sum": ev_sum,
        "evaluations_count": ev_n,
    }

  whole = summarize([rec(slice(0, 12), 90.0, 9)], 100)
  parts = summarize([rec(slice(0, 5), 30.0, 4), rec(slice(5, 12), 60.0, 5)], 100)
  assert parts == pytest.approx(whole)
  goal = out == collect.GOAL
  assert (
      whole["success_rate"] == pytest.approx(goal.mean())
      and whole["evaluations_per_replan"] == 10.0
  )
  if goal.any():
    assert whole["time_to_goal_s"] == pytest.approx(t[goal].mean())
  with pytest.raises(ValueError, match="env_chunks=3"):
    _nav(env_chunks=3)
  from superedge_jax.navigation.study import fall_lines

  assert fall_lines({"superedge": whole}) == []  # a run without the naive planner (naive=False)
  assert fall_lines({"naive": whole, "superedge": whole})[0].startswith("superedge: fall rate")


def _variant(preset, name, root, keys=None):
  """Variant ``name`` of the ablations' ``preset`` with main-job ``keys`` set for every variant
  (``--config.pipeline.<key>=<value>``)."""
  from superedge_studies import ablations
  from superedge_jax.pipeline.presets import set_key

  c = ablations.get_config(preset)
  for k, v in (keys or {}).items():
    set_key(c.pipeline, k, v)
  return ablations.variant_config(c.pipeline, name, root)


def test_ablation_variants_are_config_switches_of_the_main_job(tmp_path):
  from superedge_studies import ablations
  from superedge_jax.pipeline import study

  c = _variant("tiny", "voxel", tmp_path, {"collect.num_envs": 4, "models": "linear,mlp"})
  assert c.memory.policy == "voxel" and c.collect.num_envs == 4 and c.models == "linear,mlp"
  assert c.run_dir == str(tmp_path / "voxel") and not c.video.enabled
  study.validate(c)
  assert _variant("tiny", "no_counts", tmp_path).spec.use_counts is False
  counts = _variant(
      "tiny", "counts_cnn", tmp_path, {"models": "cnn"}
  )  # the variant's own models win
  assert (
      counts.models == "cnn_counts"
      and counts.spec.use_counts
      and ablations.nav_model(counts) == "cnn_counts"
  )
  assert (
      ablations.ordered(["counts_cnn"]) == ["base", "counts_cnn"]
      and ablations.nav_model(_variant("tiny", "base", tmp_path, {"models": "mlp,cnn"})) == "cnn"
  )
  study.validate(counts)
  assert ablations.ordered(["no_counts", "voxel"]) == [
      "base",
      "no_counts",
      "voxel",
  ]  # its data come from base
  assert _variant("tiny", "fall_labels", tmp_path).train.label == "fall"
  assert ablations.ordered(["fall_labels"]) == ["base", "fall_labels"]
  energy = _variant("tiny", "energy_regression", tmp_path)
  assert (energy.train.loss, energy.train.target, energy.spec.cost_scale) == (
      "mse",
      "energy",
      ablations.ENERGY_SCALE,
  )
  study.validate(energy)
  assert ablations.ordered(["tracking_regression"]) == ["base", "tracking_regression"]
  pits = _variant("gpu", "with_pits", tmp_path)  # its own data, from the terrains with pits
  assert pits.collect.terrain == "train_pits" and ablations.ordered(["with_pits"]) == ["with_pits"]
  study.validate(pits)
  tilt = _variant("tiny", "lidar_pitch20", tmp_path)
  assert tilt.lidar.pitch_deg == 20.0 and collect.config_from_dict(tilt).lidar.pitch_deg == 20.0
  both = _variant("tiny", "pits_pitch20", tmp_path)
  assert both.collect.terrain == "train_pits" and both.lidar.pitch_deg == 20.0
  combo = _variant("gpu", "pits_pitch20+voxel+edge_frame", tmp_path)  # every part's switches
  assert (combo.collect.terrain, combo.lidar.pitch_deg, combo.memory.policy, combo.edges.frame) == (
      "train_pits",
      20.0,
      "voxel",
      "edge",
  )
  assert combo.run_dir == str(tmp_path / "pits_pitch20+voxel+edge_frame")
  study.validate(combo)
  assert _variant("tiny", "pits_pitch20+lidar_pitch20", tmp_path).lidar.pitch_deg == 20.0  # agree
  big = _variant("gpu", "voxel+large_memory", tmp_path)
  assert (big.memory.policy, big.memory.capacity) == ("voxel", 65536) and collect.config_from_dict(
      big
  ).memory.capacity == 65536
  with pytest.raises(
      ValueError, match="'small_memory' sets memory.capacity=4096 but 'large_memory'"
  ):
    _variant("tiny", "small_memory+large_memory", tmp_path)
  # a training-only part trains on the dataset of the other parts, which runs first
  assert ablations.ordered(["voxel+no_counts", "no_counts"]) == [
      "base",
      "voxel",
      "voxel+no_counts",
      "no_counts",
  ]
  assert (
      ablations.data_source("regression+fall_labels") == "base"
      and ablations.data_source("voxel+edge_frame") == "voxel+edge_frame"
  )
  assert _variant("tiny", "voxel+no_counts", tmp_path).spec.use_counts is False
  with pytest.raises(
      ValueError,
      match=r"'nodes_200' sets graph.num_nodes=200 but 'nodes_800' sets graph.num_nodes=800",
  ):
    _variant("tiny", "nodes_200+nodes_800", tmp_path)
  with pytest.raises(ValueError, match=r"unknown ablation variant 'sparse' in 'voxel\+sparse'"):
    _variant("tiny", "voxel+sparse", tmp_path)
  nav = ablations.get_config("tiny").nav
  assert ablations.nav_settings(nav) is None  # nav.envs 0: no navigation
  nav.envs, nav.replans, nav.terrain, nav.risk_weight, nav.hysteresis = (
      8,
      30,
      "nav_test",
      "20",
      "0.2",
  )
  got = ablations.nav_settings(nav)
  assert (got.terrain, got.risk_weight, got.hysteresis, got.envs, got.replans) == (
      "nav_test",
      "20",
      "0.2",
      8,
      30,
  ) and not set(got) & set(ablations.OWN_NAV_KEYS)
  for key, value in (("risk_weight", "4,20"), ("block_threshold", "0.5,0.1")):
    bad = ablations.get_config("tiny").nav
    bad.envs, bad[key] = 2, value
    with pytest.raises(ValueError, match="one risk_weight, block_threshold and hysteresis"):
      ablations.nav_settings(bad)
  bad = ablations.get_config("tiny").nav
  bad.envs, bad.unobserved_p = 2, -0.5
  with pytest.raises(ValueError, match=r"unobserved_p"):
    ablations.nav_settings(bad)
  with pytest.raises(ValueError, match="unknown ablation variant 'sparse'"):
    _variant("tiny", "sparse", tmp_path)
  empty = ablations.get_config("tiny")
  empty.variants = " , "
  with pytest.raises(
      ValueError, match="config.variants names no variant; known: base, blame_labels"
  ):
    ablations.run_ablations(empty)
  md = ablations.table(
      {
          "base": {
              "models": {"cnn": {"auc": 0.7, "ap": 0.4}},
              "navigation": {"success_rate": 0.5, "fall_rate": 0.25},
          },
          "no_counts": {"models": {"cnn": {"auc": 0.65, "ap": 0.35}}},
          "energy_regression": {
              "models": {
                  "cnn": {"auc": 0.6, "ap": 0.3, "regression": {"r2": 0.25, "spearman": None}}
              }
          },
      }
  )
  assert (
      "| base | 0.700 / 0.400 | - | 0.50 / 0.25 |" in md
      and "| no_counts | 0.650 / 0.350 | - | - |" in md
  )
  assert "| energy_regression | 0.600 / 0.300 | 0.250 / - | - |" in md


def test_finished_variants_rerun_for_new_models_only_and_datasets_resume_under_their_settings(
    tmp_path,
):
  import json as _json
  from superedge_studies import ablations
  from superedge_jax.pipeline import study

  c = _variant("tiny", "voxel", tmp_path, {"models": "linear"})
  run = tmp_path / "voxel"
  assert ablations.to_run("voxel", c, run) is c  # nothing there yet
  run.mkdir()
  (run / "config.json").write_text(_json.dumps(c.to_dict()))
  (run / "metrics.json").write_text("{}")
  assert ablations.to_run("voxel", c, run) is None  # finished under the same settings
  assert (
      ablations.to_run(
          "voxel", _variant("tiny", "voxel", tmp_path, {"models": "mlp,linear"}), run
      ).models
      == "linear,mlp"
  )
  with pytest.raises(ValueError, match=r"memory.capacity: 1024 there, 2048 now.*another --root"):
    ablations.to_run("voxel", _variant("tiny", "voxel", tmp_path, {"memory.capacity": 2048}), run)
  assert study.config_changes({"a": {"b": 1}, "c": 2}, {"a": {"b": 1, "d": 3}, "c": 2}) == [
      ("a.d", None, 3)
  ]
  study.check_resume(_variant("tiny", "base", tmp_path), run)  # no chunks yet: anything goes
  (run / "dataset" / "train").mkdir(parents=True)
  (run / "dataset" / "train" / "chunk_00000.npz").write_bytes(b"")
  study.check_resume(_variant("tiny", "voxel", tmp_path, {"models": "mlp", "train.epochs": 9}), run)
  with pytest.raises(
      ValueError, match=r"memory.policy: 'voxel' there, 'ring' now.*mix two datasets"
  ):
    study.check_resume(_variant("tiny", "base", tmp_path), run)
  # a run collected before collect.end_without_route and route_records existed: the same data
  old = c.to_dict()
  for k in ("end_without_route", "route_records"):
    del old["collect"][k]
  (run / "config.json").write_text(_json.dumps(old))
  study.check_resume(c, run)
  ends = _variant("tiny", "voxel", tmp_path, {"models": "linear"})
  ends.collect.end_without_route = True
  with pytest.raises(ValueError, match=r"collect.end_without_route: None there, True now"):
    study.check_resume(ends, run)


def test_navigation_takes_a_runs_collection_settings(tmp_path):
  import json as _json
  from superedge_jax.navigation.study import run_collect_config
  from superedge_jax.pipeline import presets

  c = presets.get_config("tiny")
  c.memory.policy, c.graph.num_nodes = "voxel", 77
  (tmp_path / "config.json").write_text(_json.dumps(c.to_dict()))
  cfg = run_collect_config(tmp_path)
  assert (
      cfg.memory.policy == "voxel" and cfg.graph.num_nodes == 77 and cfg.lidar.azimuth_steps == 24
  )
  assert run_collect_config(None) == collect.CollectConfig()
  with pytest.raises(FileNotFoundError, match="nothere"):
    run_collect_config(tmp_path / "nothere.json")
  # each rollout gets the run's own --replans replan periods: 0.2 s each under the tiny preset's
  # 10 control steps (was --replans seconds, over the chunk, which make_collector refuses)
  from superedge_jax.navigation.study import collect_config

  nav = collect_config(
      _nav(envs=4, env_chunks=2, replans=3, config_from=str(tmp_path), terrain="tiny_test")
  )
  assert (nav.num_envs, nav.replans_per_chunk, nav.terrain, nav.memory.policy) == (
      2,
      3,
      "tiny_test",
      "voxel",
  )
  assert nav.rollout_timeout_s == pytest.approx(3 * 10 * 0.02) == 3 * collect.replan_period_s(cfg)
  assert collect_config(_nav()).rollout_timeout_s == pytest.approx(60.0)


def _nav(**kw):
  """The NavigationConfig of experiments/configs/navigate.py with ``kw`` set (as --config.k=v)."""
  from superedge_jax.navigation import study as navigation_study

  c = navigation_study.get_config()
  c.classifier = "x"
  c.update(kw)
  return navigation_study.config_from_dict(c)


def test_the_navigate_config_is_navigation_configs_defaults(tmp_path, monkeypatch):
  """One source of the navigation defaults: the config file converts to NavigationConfig's own;
  no classifier given is the shipped default, or one error where none is shipped."""
  from experiments.configs.navigate import get_config
  from superedge_jax.classifier import shipped
  from superedge_jax.navigation import study as navigation_study

  c = get_config()
  assert navigation_study.config_from_dict(c).classifier == shipped.DEFAULT
  with monkeypatch.context() as m:
    m.setattr(shipped, "SHIPPED_DIR", tmp_path / "none")
    with pytest.raises(ValueError, match="config.classifier"):
      navigation_study.config_from_dict(c)
  c.classifier = "ck/cnn"
  assert (
      navigation_study.config_from_dict(c)
      == navigation_study.NavigationConfig(classifier="ck/cnn").validate()
  )  # envs 0 resolved for the backend: 32 on this CPU
  assert navigation_study.config_from_dict(c).envs == navigation_study.DEFAULT_ENVS["cpu"]
  c.naive_from, c.resume_dir, c.risk_weight = "a,b", "r", "4,20"
  got = navigation_study.config_from_dict(c)
  assert got.naive_from == ("a", "b") and got.resume_dir == "r" and got.risk_weights == (4.0, 20.0)
  with pytest.raises(ValueError, match="unknown config key config.bogus"):
    navigation_study.config_from_dict({**c.to_dict(), "bogus": 1})


def test_the_hazard_risk_config_is_hazard_configs_defaults_and_names_bad_keys():
  from superedge_jax.navigation import hazards

  c = hazards.get_config()
  c.classifier = "ck"
  assert hazards.config_from_dict(c) == hazards.HazardConfig(
      classifier="ck"
  )  # the config file is HazardConfig's defaults
  c.classifier, c.terrain = "unused", "test"
  with pytest.raises(ValueError, match="'test'.*mixture"):
    hazards.run_and_write(c)
  c.classifier = ""
  with pytest.raises(ValueError, match="config.classifier"):
    hazards.config_from_dict(c)
  c.classifier, c.terrain, c.observe_from = "unused", "nav_test", "-1"
  with pytest.raises(ValueError, match="config.observe_from"):
    hazards.config_from_dict(c)
  c.observe_from = "1,x"
  with pytest.raises(ValueError, match="config.observe_from='1,x'"):
    hazards.config_from_dict(c)


def test_hazard_risk_judges_the_raised_tile_and_not_the_flat_ones():
  from superedge_jax.navigation.hazards import edge_probabilities, edge_tiles

  size, cell = (4.0, 4.0), 0.1
  g = planning_graph.build_graph(size, planning_graph.GraphConfig(num_nodes=80, k=6))
  x = -4.0 + np.arange(81) * cell
  X, Y = np.meshgrid(x, x)
  heights = jnp.asarray(
      np.where((X > -1e-6) & (Y > -1e-6), 0.5, 0.0), jnp.float32
  )  # tile (1, 1) of 2 x 2 raised

  def unsafe_above(h, c, d):  # relative to the ground under the edge's first node + the base height
    return (jnp.max(jnp.where(c > 0, h, -jnp.inf), axis=(1, 2)) > -0.3).astype(jnp.float32)

  p = np.asarray(
      jax.jit(
          lambda h: edge_probabilities(
              risk.fixed_edge_model(unsafe_above),
              g,
              h,
              size,
              cell,
              perception_edges.EdgeConfig(half_side=0.5, grid=8),
          )
      )(heights)
  )
  tr, tc = edge_tiles(g, size, 2)
  a, b = (
      np.asarray(g.nodes)[np.asarray(g.edges)[:, 0]],
      np.asarray(g.nodes)[np.asarray(g.edges)[:, 1]],
  )
  np.testing.assert_array_equal(
      tr[0], (a[:, 1] >= 0).astype(int)
  )  # first sample: the first node's tile
  np.testing.assert_array_equal(tc[-1], (b[:, 0] >= 0).astype(int))
  lo = (
      np.maximum(a, b).max(1) < -0.6
  )  # both ends well inside the flat quadrant (-x, -y), > R from the block
  on = np.minimum(a, b).min(1) > 1.0  # both ends on the raised tile
  assert lo.sum() > 3 and on.sum() > 3
  assert np.all(p[lo] == 0.0)
  assert np.all(p[on] == 0.0)  # on top of the block, its region is level with the robot: not risky
  climb = (
      ~((tr[0] == 1) & (tc[0] == 1)) & (tr[-1] == 1) & (tc[-1] == 1)
  )  # from off the block onto it
  assert climb.sum() > 3 and np.all(p[climb] == 1.0)  # an edge that climbs onto it sees it rise


def test_end_tiles_name_the_tile_under_each_rollouts_last_sample():
  from superedge_jax.navigation.records import end_tiles, summarize
  from superedge_jax.sim import terrain

  dist = terrain.distribution_from_dict(
      {
          "name": "two_tiles",
          "size": [4.0, 4.0],
          "cell": 0.1,
          "components": [
              {
                  "family": "mixture",
                  "weight": 1.0,
                  "difficulty": [1.0, 1.0],
                  "params": {"families": ["flat", "stairs"], "tiles": 2},
              }
          ],
      }
  )
  n, key = 8, jax.random.key(3)
  centres = np.array([[-2.0, -2.0], [2.0, -2.0], [-2.0, 2.0], [2.0, 2.0]])  # tile centres (x, y)
  pick = np.arange(n) % 4
  # 6 samples per env: rollout 0 until sample 3 (its last one at a tile centre), then rollout 1
  xy = np.zeros((n, 6, 2), np.float32)
  xy[:, 3] = centres[pick]
  xy[:, 4:] = -centres[pick][:, None]  # rollout 1's samples are elsewhere: they must not count
  rid = np.broadcast_to(np.array([0, 0, 0, 0, 1, 1]), (n, 6))
  samples = env.Sample(
      xy,
      np.zeros((n, 6)),
      np.zeros((n, 6)),
      rid,
      np.ones((n, 6), bool),
      np.zeros((n, 6, 0)),
      np.zeros((n, 6)),
      np.zeros((n, 6)),
  )
  kinds = end_tiles(dist, key, samples)
  fields = jax.vmap(lambda k: terrain.sample_terrain(k, dist).heightfield.data)(
      collect.first_terrain_keys(key, n)
  )
  for e in range(n):  # the field's own heights around that centre: level on flat tiles only
    (x, y), h = centres[pick[e]], np.asarray(fields[e])
    c, r = int(round((x + 4.0) / 0.1)), int(round((y + 4.0) / 0.1))
    patch = h[r - 8 : r + 9, c - 8 : c + 9]
    assert kinds[e] == ("flat" if np.ptp(patch) == 0.0 else "stairs"), (e, kinds[e], np.ptp(patch))
  assert set(kinds) == {"flat", "stairs"}
  out = np.array(
      [
          collect.FELL,
          collect.GOAL,
          collect.STUCK,
          collect.FELL,
          collect.FELL,
          collect.GOAL,
          collect.STUCK,
          collect.FELL,
      ]
  )
  rec = lambda sl: {
      "outcome": out[sl].tolist(),
      "end_time": [1.0] * len(out[sl]),
      "walked": [1.0] * len(out[sl]),
      "evaluations_sum": 0.0,
      "evaluations_count": 0,
      "end_tile": kinds[sl],
  }
  by = summarize([rec(slice(0, 3)), rec(slice(3, 8))], 10)["outcomes_by_end_tile"]
  for kind in ("flat", "stairs"):
    assert by[kind]["fell"] == sum(1 for o, k in zip(out, kinds) if o == collect.FELL and k == kind)
  assert sum(sum(v.values()) for v in by.values()) == n
  assert end_tiles(terrain.load_distribution("test"), key, samples) is None  # not one tiled mixture


@pytest.mark.slow
def test_approach_observation_sees_flat_ground_from_behind_the_edge():
  from superedge_jax.navigation.hazards import approach_observation
  from superedge_jax.perception import lidar
  from superedge_jax.sim.scene.anymal_c import STANDING_HEIGHT

  size, cell = (6.0, 6.0), 0.1
  heights = jnp.zeros((121, 121), jnp.float32)
  lid = lidar.LidarConfig(azimuth_steps=90, max_range=8.0)
  ecfg = perception_edges.EdgeConfig(half_side=1.0, grid=8, frame="world")  # rows along world y
  a, b = jnp.array([0.5, -1.0]), jnp.array([0.5, 0.0])  # heading +y
  f = approach_observation(heights, size, cell, a, b, 2.0, lid, ecfg, scans=3)
  seen = np.asarray(f.counts) > 0
  assert int(f.n_points) > 10 and seen.any()
  # flat ground, the reference the base over it: every observed cell at minus the standing height
  np.testing.assert_allclose(np.asarray(f.heights)[seen], -STANDING_HEIGHT, atol=1e-5)
  # one scan, 2 m before a on the line through b: the lowest ray meets the ground only beyond
  # (mount height) / tan(15 deg) of the lidar (mounted behind the base), so the near rows stay empty
  one = approach_observation(heights, size, cell, a, b, 2.0, lid, ecfg, scans=1)
  assert 0 < int(one.n_points) < int(f.n_points)  # the farther scans add points
  mount = STANDING_HEIGHT + lidar.LidarConfig().mount[2]
  reach = (
      -1.0 - 2.0 + (mount / np.tan(np.deg2rad(15.0)) + lidar.LidarConfig().mount[0])
  )  # y of the nearest ground hit
  rows_y = (
      -1.5 + (np.arange(8) + 0.5) * 0.25
  )  # cell-centre y of the field around the midpoint (0.5, -0.5)
  seen1 = np.asarray(one.counts) > 0
  assert (
      not seen1[rows_y < reach - 0.15].any() and seen1[rows_y > reach + 0.15].any()
  )  # (ring by ring)
  assert seen[rows_y < reach - 0.15].any()  # ... which the scans from 2.5 and 3 m do see
  pitched = approach_observation(
      heights, size, cell, a, b, 2.0, dataclasses.replace(lid, pitch_deg=10.0), ecfg, scans=1
  )
  assert np.asarray(pitched.counts)[
      rows_y < reach - 0.15
  ].any()  # tilted down, the lidar sees nearer ground


def test_corridor_and_ground_spread_against_numpy():
  from superedge_jax.navigation.hazards import corridor_spread, ground_spread

  rng = np.random.default_rng(0)
  h = rng.normal(size=(8, 8)).astype(np.float32)
  c = (rng.uniform(size=(8, 8)) < 0.6).astype(np.float32)
  for frame in ("world", "edge"):
    ec = perception_edges.EdgeConfig(half_side=1.0, grid=8, frame=frame)
    a, b = jnp.array([2.0, 1.0]), jnp.array([2.6, 1.8])
    got = float(
        corridor_spread(
            perception_edges.EdgeField(jnp.asarray(h), jnp.asarray(c), jnp.int32(0)), a, b, ec
        )
    )
    centre = (np.arange(8) + 0.5) / 8 * 2.0 - 1.0
    half = np.linalg.norm(np.asarray(b - a)) / 2
    if frame == "world":
      sa, sb = np.asarray(a - (a + b) / 2), np.asarray(b - (a + b) / 2)
    else:
      sa, sb = np.array([-half, 0.0]), np.array([half, 0.0])
    keep = []
    for i in range(8):  # row: region y
      for j in range(8):  # column: region x
        q = np.array([centre[j], centre[i]])
        t = np.clip(np.dot(q - sa, sb - sa) / np.dot(sb - sa, sb - sa), 0, 1)
        if np.linalg.norm(sa + t * (sb - sa) - q) < 0.3 and c[i, j] > 0:
          keep.append(h[i, j])
    assert len(keep) >= 2
    assert got == pytest.approx(max(keep) - min(keep), abs=1e-6), frame
  # a 0.3 m step across x = 0: an edge over it spreads by the step, one beside it not at all
  x = -2.0 + np.arange(41) * 0.1
  step = jnp.asarray(np.where(x[None, :] >= 0.0, 0.3, 0.0).repeat(41, 0), jnp.float32)
  assert float(
      ground_spread(step, (2.0, 2.0), 0.1, jnp.array([-1.0, 0.0]), jnp.array([1.0, 0.5]))
  ) == pytest.approx(0.3, abs=1e-5)
  assert float(
      ground_spread(step, (2.0, 2.0), 0.1, jnp.array([0.5, -1.0]), jnp.array([1.5, 1.0]))
  ) == pytest.approx(0.0, abs=1e-6)


def test_navigation_figure_draws_every_planner(tmp_path):
  from superedge_jax.navigation import figures as nav_figures

  row = lambda s, f, t: {
      "rollouts": 64,
      "success_rate": s,
      "fall_rate": f,
      "stuck_rate": 1 - s - f - t,
      "timeout_or_running_rate": t,
      "time_to_goal_s": 20.0 if s else None,
      "path_length_m": 10.0 if s else None,
      "evaluations_per_replan": 120.0 * (s > 0.3),
      "graph_edges": 1790,
  }
  path = tmp_path / "nav.png"
  nav_figures.navigation_figure(
      {
          "naive": row(0.3, 0.25, 0.0),
          "superedge": row(0.4, 0.1, 0.3),
          "gives_up": {**row(0.3, 0.1, 0.0), "stuck_rate": 0.2, "no_route_rate": 0.4},
          "none_arrived": row(0.0, 0.5, 0.0),
      },
      path,
      title="test",
  )
  import matplotlib.image as mpimg

  img = mpimg.imread(path)
  assert img.shape[0] > 300 and img.shape[1] > 1000 and img[..., :3].std() > 0.05


def _robots(n, points, graph, seed=0):
  """Robots at the centre of their own fractal terrains with memories spread over 9 m (the
  replan benchmark's scene), half of each memory masked out."""
  from benchmarks.bench_superedge_plan import robots

  pts, ref_z, goals = jax.jit(lambda k: robots(k, n, points, graph))(jax.random.key(seed))
  valid = jax.random.uniform(jax.random.key(seed + 1), pts.shape[:2]) < 0.5
  return pts, valid, ref_z, goals


@pytest.mark.parametrize("frame", ["world", "edge"])
def test_every_edges_field_in_one_pass_equals_each_edges_own_binning(frame):
  from superedge_jax.planning import edge_bins

  g = planning_graph.build_graph((10.0, 10.0), planning_graph.GraphConfig(num_nodes=120))
  cfg = perception_edges.EdgeConfig(frame=frame)
  pts, valid, ref_z, _ = _robots(2, 3000, g)
  # points outside every region too: beyond the grid, on a region's border, exactly at a midpoint
  mid = 0.5 * (g.nodes[g.edges[:, 0]] + g.nodes[g.edges[:, 1]])
  extra = jnp.asarray(
      [
          [30.0, 0.0, 1.0],
          [-12.0, -12.0, 0.0],
          [float(mid[0, 0]) + 1.0, float(mid[0, 1]), 0.3],
          [float(mid[3, 0]), float(mid[3, 1]), 0.7],
      ],
      jnp.float32,
  )
  pts = pts.at[0, :4].set(extra)
  valid = valid.at[0, :4].set(True)
  bins = edge_bins.build_edge_bins(g, cfg, cell=0.3)
  xy = jnp.asarray([[0.3, -0.2], [-2.0, 1.5]], jnp.float32)
  got = jax.jit(jax.vmap(lambda p, v, r, z: edge_bins.all_edge_fields(bins, g, p, v, r, z, cfg)))(
      pts, valid, xy, ref_z
  )
  a, b = jax.vmap(lambda r: edge_bins.oriented_edges(g, r))(xy)
  ref = jax.jit(
      jax.vmap(
          lambda p, v, aa, bb, z: jax.vmap(
              lambda a1, b1: perception_edges.edge_heightfield(p, v, a1, b1, z, cfg)
          )(aa, bb)
      )
  )(pts, valid, a, b, ref_z)
  np.testing.assert_array_equal(got.counts, ref.counts)
  np.testing.assert_array_equal(got.n_points, ref.n_points)
  np.testing.assert_allclose(got.heights, ref.heights, atol=2e-6)
  assert int(ref.n_points.min()) == 0 < int(ref.n_points.max())  # both empty and observed regions
  with pytest.raises(ValueError, match="concrete graph"):
    jax.jit(lambda nodes: edge_bins.build_edge_bins(dataclasses.replace(g, nodes=nodes), cfg))(
        g.nodes
    )


@pytest.mark.slow
def test_replan_with_one_binning_pass_and_prefetch_returns_the_per_edge_plans():
  from superedge_jax.planning import edge_bins

  g = planning_graph.build_graph((10.0, 10.0), planning_graph.GraphConfig(num_nodes=150))
  ecfg = perception_edges.EdgeConfig()
  pts, valid, ref_z, goals = _robots(6, 4000, g, seed=2)
  start = planning_graph.nearest_node(g, jnp.zeros(2))

  def rough(h, c, d):  # risk grows with the observed relief: a smooth stand-in for a classifier
    top = jnp.max(jnp.where(c > 0, h, -1.0), axis=(1, 2))
    low = jnp.min(jnp.where(c > 0, h, 1.0), axis=(1, 2))
    return jax.nn.sigmoid(8.0 * (top - low) - 2.0)

  model, bins = risk.fixed_edge_model(rough), edge_bins.build_edge_bins(g, ecfg)

  def plans(nav, env_batch=0):
    one = lambda p, v, z, gl: risk.superedge_plan(
        g, p, v, jnp.zeros(2), z, start, gl, model, ecfg, nav, max_path_len=48, bins=bins
    )
    f = lambda *xs: risk.plan_envs(one, xs, env_batch)
    return jax.jit(f)(pts, valid, ref_z, goals)

  kw = {"risk_weight": 20.0, "max_rounds": 256}  # every replan runs until its path is fully judged
  base = plans(risk.NavConfig(binning="per_edge", **kw))
  assert int(base.rounds.max()) < 256 and bool(base.plan.found.all())
  # each robot's LazySP on its own (1), or in batches of 4 of the 6 robots: the same replans
  for b in (1, 4):
    alone = plans(risk.NavConfig(binning="per_edge", **kw), env_batch=b)
    for x, y in zip(jax.tree.leaves(alone), jax.tree.leaves(base)):
      np.testing.assert_array_equal(x, y)
  with pytest.raises(ValueError, match="env_batch must be >= 0"):
    risk.plan_envs(lambda x: x, (jnp.zeros(2),), -1)
  for nav in (
      risk.NavConfig(**kw),
      risk.NavConfig(prefetch=64, eval_batch=47, **kw),
      risk.NavConfig(settle_unobserved=True, **kw),
      risk.NavConfig(settle_unobserved=True, prefetch=32, **kw),
      risk.NavConfig(settle_unobserved=True, prefetch=32, search="sweep", **kw),
      risk.NavConfig(settle_unobserved=True, prefetch=32, judgement="last", **kw),
      risk.NavConfig(search="sweep", **kw),
      risk.NavConfig(prefetch=10_000, **kw),
  ):
    r = plans(nav)
    np.testing.assert_array_equal(r.plan.nodes, base.plan.nodes)
    np.testing.assert_allclose(r.plan.cost, base.plan.cost, rtol=1e-6)
    if nav.prefetch == 64:
      assert int(r.rounds.max()) < int(base.rounds.max())
    if nav.settle_unobserved and not nav.prefetch:  # fewer judged: the unobserved ones are settled
      assert int(r.evaluations.sum()) < int(base.evaluations.sum())
  assert (
      int(r.rounds.max()) == 0 and int(r.evaluations.min()) == g.num_edges
  )  # every edge once, one A*
  prior = {
      **kw,
      "unobserved_p": 0.2,
  }  # unobserved edges at a prior: settled at that cost, the same plans
  base = plans(risk.NavConfig(binning="per_edge", **prior))
  for nav in (
      risk.NavConfig(settle_unobserved=True, **prior),
      risk.NavConfig(settle_unobserved=True, prefetch=32, hysteresis=0.0, **prior),
  ):
    r = plans(nav)
    np.testing.assert_array_equal(r.plan.nodes, base.plan.nodes)
    np.testing.assert_allclose(r.plan.cost, base.plan.cost, rtol=1e-6)
  with pytest.raises(ValueError, match="settle_unobserved needs binning='once'"):
    risk.NavConfig(settle_unobserved=True, binning="per_edge").validate()
  with pytest.raises(ValueError, match="binning must be one of"):
    risk.NavConfig(binning="sometimes").validate()
  with pytest.raises(ValueError, match="concrete graph"):  # the index is built from the graph given
    jax.jit(
        lambda nodes: risk.superedge_plan(
            dataclasses.replace(g, nodes=nodes),
            pts[0],
            valid[0],
            jnp.zeros(2),
            ref_z[0],
            start,
            goals[0],
            model,
            ecfg,
            risk.NavConfig(),
        )
    )(g.nodes)


@pytest.mark.slow
def test_a_judged_edge_keeps_its_judgement_after_its_points_are_gone(graph):
  """The block seen once, then forgotten by the point memory: the planner without a kept
  judgement walks through it again, "last" and "max" keep routing around it; "max" keeps the
  largest p where a later look says less; a wall across the square leaves no acceptable route,
  which ``refuse_blocked`` reports as not found."""
  pts = _world_points()
  nodes = np.asarray(graph.nodes)
  start = int(np.argmin(np.linalg.norm(nodes - [-3.0, 0.0], axis=1)))
  goal = int(np.argmin(np.linalg.norm(nodes - [3.0, 0.0], axis=1)))
  ecfg = perception_edges.EdgeConfig(half_side=0.5, grid=16)
  model = _tall_patch_model()

  def replan(nav, valid, belief):
    return jax.jit(
        lambda v, b: risk.superedge_plan(
            graph, pts, v, jnp.asarray(nodes[start]), 0.0, start, goal, model, ecfg, nav, belief=b
        )
    )(valid, belief)

  def crosses(plan):
    path = [int(i) for i in np.asarray(plan.nodes) if i >= 0]
    return any(_crosses_box(nodes[i], nodes[j]) for i, j in zip(path[:-1], path[1:]))

  seen, forgotten = jnp.ones(pts.shape[0], bool), jnp.zeros(pts.shape[0], bool)
  empty = jnp.full((graph.num_edges,), jnp.nan, jnp.float32)
  kw = dict(settle_unobserved=True, prefetch=graph.num_edges, search="sweep")
  for judgement in ("none", "last", "max"):
    nav = risk.NavConfig(judgement=judgement, **kw).validate()
    first = replan(nav, seen, empty)
    assert bool(first.plan.found) and not crosses(first.plan)
    b = np.asarray(first.belief)
    assert np.nanmax(b) == 1.0 and np.isfinite(b).sum() > 0  # the block's edges were judged p = 1
    second = replan(nav, forgotten, first.belief)
    assert crosses(second.plan) == (judgement == "none"), judgement
    if judgement != "none":  # nothing observed now: the belief is kept as it was
      np.testing.assert_array_equal(np.asarray(second.belief), b)
  # "max": a later, lower judgement does not lower the kept one; "last" takes it
  high = jnp.where(jnp.isnan(empty), 0.9, 0.0)
  p = jnp.zeros((graph.num_edges,), jnp.float32)
  judged = jnp.arange(graph.num_edges) % 2 == 0
  for judgement, want in (("max", 0.9), ("last", 0.0)):
    nav = risk.NavConfig(judgement=judgement, **kw)
    b = np.asarray(risk.update_belief(high, p, judged, nav))
    np.testing.assert_allclose(b[np.asarray(judged)], want)
    np.testing.assert_allclose(b[~np.asarray(judged)], 0.9)
  # a wall from one border to the other: every route crosses a blocked edge
  xs = np.arange(-4, 4, CELL) + CELL / 2
  X, Y = np.meshgrid(xs, xs)
  wall = np.where(np.abs(X) < 0.6, 0.5, 0.0)
  wpts = jnp.asarray(np.stack([X.ravel(), Y.ravel(), wall.ravel()], 1), jnp.float32)
  for refuse in (False, True):
    nav = risk.NavConfig(refuse_blocked=refuse, **kw)
    r = jax.jit(
        lambda: risk.superedge_plan(
            graph, wpts, seen, jnp.asarray(nodes[start]), 0.0, start, goal, model, ecfg, nav
        )
    )()
    assert bool(r.plan.found) == (not refuse)
  with pytest.raises(ValueError, match="judgement='last' needs settle_unobserved"):
    risk.NavConfig(judgement="last").validate()
  with pytest.raises(ValueError, match="judgement must be one of"):
    risk.NavConfig(judgement="forever").validate()
  with pytest.raises(ValueError, match="search must be one of"):
    risk.NavConfig(search="bfs").validate()
  with pytest.raises(ValueError, match="refuse_blocked needs block_cost > 0"):
    risk.NavConfig(refuse_blocked=True, block_cost=0.0).validate()


def _scipy_cost(graph, cost, start, goal):
  from scipy.sparse import csr_matrix
  from scipy.sparse.csgraph import dijkstra

  e, n = np.asarray(graph.edges), graph.num_nodes
  m = csr_matrix((np.asarray(cost, np.float64), (e[:, 0], e[:, 1])), shape=(n, n))
  return dijkstra(m, directed=False, indices=start)[goal]


def test_route_scale_favours_the_last_plan_ahead_of_the_robot_only(graph):
  nodes = np.asarray(graph.nodes)
  start = int(np.argmin(np.linalg.norm(nodes - [-3.0, 0.0], axis=1)))
  goal = int(np.argmin(np.linalg.norm(nodes - [3.0, 0.0], axis=1)))
  prev = planner.astar(graph, start, goal, graph.edge_length, max_path_len=64)
  path = [int(i) for i in np.asarray(prev.nodes) if i >= 0]
  eids = np.asarray(prev.edges)[: len(path) - 1]
  mid = path[3]
  s = np.asarray(risk.route_scale(graph, prev.nodes, mid, 0.25))
  np.testing.assert_array_equal(
      np.flatnonzero(s != 1.0), np.sort(eids[3:])
  )  # behind the robot: not favoured
  np.testing.assert_allclose(s[eids[3:]], 0.75)
  off = int(
      np.setdiff1d(np.arange(graph.num_nodes), path)[0]
  )  # the robot is off the last route: all of it
  np.testing.assert_array_equal(
      np.flatnonzero(np.asarray(risk.route_scale(graph, prev.nodes, off, 0.25)) != 1), np.sort(eids)
  )
  none = jnp.full_like(prev.nodes, -1)  # before the first plan
  assert np.all(np.asarray(risk.route_scale(graph, none, start, 0.25)) == 1.0)
  with pytest.raises(ValueError, match="hysteresis must be in"):
    risk.NavConfig(hysteresis=1.0).validate()


def _random_trip(graph, rng):
  """A start on the graph's left, a goal on its right, the robot at the start, and a last plan
  between them: a shortest path on randomly perturbed lengths (another route)."""
  nodes = np.asarray(graph.nodes)
  start = int(np.argmin(np.linalg.norm(nodes - [-3.0, rng.uniform(-2, 2)], axis=1)))
  goal = int(np.argmin(np.linalg.norm(nodes - [3.0, rng.uniform(-2, 2)], axis=1)))
  lengths = graph.edge_length * jnp.asarray(rng.uniform(1, 3, graph.num_edges))
  prev = planner.astar(graph, start, goal, lengths, max_path_len=64)
  return start, goal, jnp.asarray(nodes[start]), prev


@pytest.mark.slow
@pytest.mark.parametrize("h", [0.0, 0.15, 0.4])
def test_hysteresis_plan_is_the_best_path_under_the_scaled_costs(graph, h):
  """LazySP with the scaled costs and heuristic weight 1 - h returns scipy's shortest path cost
  of the fully evaluated, scaled costs; a last route cheaper than (1 - h)^-1 times the best is
  kept, one dearer is left."""
  pts = _world_points()
  valid = jnp.ones(pts.shape[0], bool)
  nodes = np.asarray(graph.nodes)
  ecfg = perception_edges.EdgeConfig(half_side=0.5, grid=16)
  nav = risk.NavConfig(risk_weight=4.0, min_points=0, hysteresis=h)
  model = _tall_patch_model()
  from superedge_jax.planning import edge_bins

  rng = np.random.default_rng(0)
  branches = []
  for trial in range(3):
    start, goal, robot, prev = _random_trip(graph, rng)
    res = jax.jit(
        lambda p: risk.superedge_plan(
            graph, pts, valid, robot, 0.0, start, goal, model, ecfg, nav, previous=p
        )
    )(prev.nodes)
    f = edge_bins.all_edge_fields(
        edge_bins.build_edge_bins(graph, ecfg), graph, pts, valid, robot, 0.0, ecfg
    )
    true = risk.edge_costs(
        model.predict(f.heights, f.counts, None), graph.edge_length, f.n_points >= 0, nav
    )
    scaled = np.asarray(true) * np.asarray(risk.route_scale(graph, prev.nodes, start, h))
    assert bool(res.plan.found)
    np.testing.assert_allclose(
        float(res.plan.cost), _scipy_cost(graph, scaled, start, goal), rtol=1e-5
    )
    best = _scipy_cost(graph, np.asarray(true), start, goal)
    prev_true = float(np.asarray(true)[np.asarray(prev.edges)[np.asarray(prev.edges) >= 0]].sum())
    kept = np.array_equal(np.asarray(res.plan.nodes), np.asarray(prev.nodes))
    shared = np.intersect1d(
        np.asarray(res.plan.edges), np.asarray(prev.edges)[np.asarray(prev.edges) >= 0]
    )
    if (
        1 - h
    ) * prev_true < best - 1e-4:  # the last route (or a route along part of it) beats the best one
      assert float(res.plan.cost) <= (1 - h) * prev_true + 1e-4 and shared.size > 0, (
          trial,
          h,
          prev_true,
          best,
      )
      branches.append("kept")
    elif prev_true > best + 1e-4 and h == 0:
      assert not kept
      branches.append("left")
  assert (
      (branches == ["left"] * 3) if h == 0 else ("kept" in branches)
  ), branches  # both cases are met


@pytest.mark.slow
def test_commit_after_turn_backs_plans_as_the_commit_hysteresis(graph):
  """With ``commit_after`` n, a rollout that turned back fewer than n times plans as with the
  hysteresis, one that turned back n times or more as with ``commit_hysteresis`` (the count is
  traced: one compiled planner serves both), and a route dearer than the best by less than
  the committed share is kept."""
  pts = _world_points()
  valid = jnp.ones(pts.shape[0], bool)
  nodes = np.asarray(graph.nodes)
  ecfg = perception_edges.EdgeConfig(half_side=0.5, grid=16)
  model = _tall_patch_model()
  base = dict(risk_weight=4.0, min_points=0)
  commit = risk.NavConfig(**base, hysteresis=0.1, commit_after=2, commit_hysteresis=0.6)
  rng = np.random.default_rng(1)
  navs = {h: risk.NavConfig(**base, hysteresis=h) for h in (0.1, 0.6)}
  jitted = {
      k: jax.jit(
          lambda p, t, s, g, r, nav=nav: risk.superedge_plan(
              graph, pts, valid, r, 0.0, s, g, model, ecfg, nav, previous=p, turn_backs=t
          )
      )
      for k, nav in (("commit", commit), *navs.items())
  }
  plan_as = lambda k, prev, tb: jitted[k](prev, tb, start, goal, robot)
  differ = 0
  for trial in range(4):
    start, goal, robot, prev = _random_trip(graph, rng)
    prev = prev.nodes
    for tb, h in ((0, 0.1), (1, 0.1), (2, 0.6), (5, 0.6)):
      got = plan_as("commit", prev, jnp.int32(tb))
      want = plan_as(h, prev, jnp.int32(0))
      np.testing.assert_array_equal(np.asarray(got.plan.nodes), np.asarray(want.plan.nodes))
      np.testing.assert_allclose(float(got.plan.cost), float(want.plan.cost), rtol=1e-6)
    low = plan_as("commit", prev, jnp.int32(1)).plan.nodes
    high = plan_as("commit", prev, jnp.int32(2)).plan.nodes
    differ += not np.array_equal(np.asarray(low), np.asarray(high))
    if not np.array_equal(np.asarray(low), np.asarray(prev)):
      shared = np.intersect1d(np.asarray(high), np.asarray(prev)[np.asarray(prev) >= 0])
      assert shared.size >= 2  # committed: along at least part of the last route
  assert differ > 0  # the committed plan differs from the uncommitted one somewhere
  assert float(risk.route_hysteresis(commit, None)) == 0.1  # outside a rollout: no count
  for bad in (dict(commit_after=-1), dict(hysteresis=0.3, commit_hysteresis=0.2)):
    with pytest.raises(ValueError, match="commit_after >= 0"):
      risk.NavConfig(**{"hysteresis": 0.1, "commit_after": 1, **bad}).validate()


def test_turned_back_counts_a_first_edge_against_the_last_ones():
  from superedge_jax.rollout.env import turned_back

  path = lambda *xy: jnp.asarray(xy, jnp.float32)
  ok = jnp.ones(3, bool)
  east = path([0, 0], [1, 0], [2, 0])
  assert bool(turned_back(east, ok, path([1, 0], [0, 0], [-1, 0]), ok))  # straight back
  assert bool(turned_back(east, ok, path([1, 0], [0.2, 0.3], [0, 1]), ok))  # cosine -0.94
  assert not bool(turned_back(east, ok, path([1, 0], [1, 1], [2, 1]), ok))  # a right angle
  assert not bool(turned_back(east, ok, path([1, 0], [2, 0], [3, 0]), ok))  # on along it
  first = jnp.array([True, False, False])  # before the first plan / no plan found
  assert not bool(turned_back(east, first, path([1, 0], [0, 0], [-1, 0]), ok))
  assert not bool(turned_back(east, ok, path([1, 0], [0, 0], [-1, 0]), first))


@pytest.mark.slow
def test_terrain_fields_in_batches_are_each_edges_own_field(graph, monkeypatch):
  """The privileged planner's fields, made a batch of edges at a time (a batch that does not
  divide the edge count included), are each edge's ``true_heightfield`` on the terrain."""
  from superedge_jax.planning import edge_bins
  from superedge_jax.sim import terrain

  hf = terrain.sample_terrain(jax.random.key(2), terrain.load_distribution("test")).heightfield
  ecfg = perception_edges.EdgeConfig(half_side=0.5, grid=8)
  a, b = edge_bins.oriented_edges(graph, jnp.array([0.3, -0.2]))
  monkeypatch.setattr(risk, "TERRAIN_BATCH", 37)
  assert graph.num_edges % 37
  got = jax.jit(lambda a, b: risk.terrain_fields(hf, a, b, 0.1, ecfg))(a, b)
  idx = np.random.default_rng(0).choice(graph.num_edges, 25, replace=False)
  for e in idx:
    want = perception_edges.true_heightfield(hf, a[e], b[e], 0.1, ecfg, sub=1)
    np.testing.assert_allclose(np.asarray(got.heights[e]), np.asarray(want), atol=1e-6)
  assert np.all(np.asarray(got.counts) == 1) and np.all(np.asarray(got.n_points) == 64)
  assert float(np.ptp(np.asarray(got.heights))) > 0.01  # the terrain is not flat there


def test_judging_many_edges_in_batches_equals_one_batch(monkeypatch):
  """More edges than ``JUDGE_BATCH`` (a batch that does not divide them included) are judged a
  batch at a time, with the p of judging them all at once."""
  rng = np.random.default_rng(3)
  h = jnp.asarray(rng.normal(0, 0.1, (53, 8, 8)), jnp.float32)
  c = jnp.asarray(rng.integers(0, 3, (53, 8, 8)), jnp.float32)
  d = jnp.asarray(rng.uniform(0, 5, 53), jnp.float32)
  model = risk.fixed_edge_model(
      lambda hh, cc, dd: jax.nn.sigmoid(
          jnp.std(hh, axis=(1, 2)) * 10 + jnp.mean(cc, axis=(1, 2)) - dd
      )
  )
  want = np.asarray(model.predict(h, c, d))
  monkeypatch.setattr(risk, "JUDGE_BATCH", 16)
  got = np.asarray(jax.jit(lambda *x: risk.batched_predict(model, *x))(h, c, d))
  assert got.shape == (53,)
  np.testing.assert_allclose(got, want, rtol=1e-6)
  assert np.ptp(want) > 0.1  # the edges differ


def test_a_planner_gives_up_after_its_turn_backs(graph):
  """``give_up_after`` n: the same plan below n turn-backs, no plan (found False) from n on."""
  pts = _world_points()
  valid = jnp.ones(pts.shape[0], bool)
  nodes = np.asarray(graph.nodes)
  ecfg = perception_edges.EdgeConfig(half_side=0.5, grid=16)
  nav = risk.NavConfig(risk_weight=4.0, min_points=0, give_up_after=3)
  start = int(np.argmin(np.linalg.norm(nodes - [-3.0, 0.0], axis=1)))
  goal = int(np.argmin(np.linalg.norm(nodes - [3.0, 0.0], axis=1)))
  robot, model = jnp.asarray(nodes[start]), _tall_patch_model()
  args = (graph, pts, valid, robot, 0.0, start, goal, model, ecfg, nav)
  run = jax.jit(lambda t: risk.superedge_plan(*args, turn_backs=t).plan)
  plans = [run(jnp.int32(t)) for t in (0, 2, 3, 7)]
  assert [bool(p.found) for p in plans] == [True, True, False, False]
  np.testing.assert_array_equal(np.asarray(plans[0].nodes), np.asarray(plans[2].nodes))
  with pytest.raises(ValueError, match="give_up_after >= 0"):
    risk.NavConfig(give_up_after=-1).validate()
