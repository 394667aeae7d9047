"""The navigation study of experiments/navigate.py (``navigation.study.run_and_write`` of its config) end to end under the tiny preset's collection settings (0.2 s replan
periods): both planners' results, their resume records, and the labelled examples of the
edges each planner's robots planned (``--examples_dir``)."""

import pytest
import json

import numpy as np

from superedge_jax.data import dataset
from superedge_jax.pipeline import presets


@pytest.mark.slow
def test_navigate_writes_each_planners_labelled_edges_and_resumes_them(tmp_path, monkeypatch):
  from experiments.configs.classifier import get_config
  from experiments.configs.navigate import get_config as nav_config
  from superedge_jax.navigation import study
  from superedge_jax.sim.locomotion import policy_by_name
  from superedge_jax.classifier.study import train_classifiers

  monkeypatch.setenv(
      "SUPEREDGE_JAX_CACHE", str(tmp_path / "cache")
  )  # the re-run's collectors: cache hits
  run = tmp_path / "run"
  run.mkdir()
  (run / "config.json").write_text(json.dumps(presets.get_config("tiny").to_dict()))
  cfg = get_config()  # a linear classifier of the run's 16 x 16 fields, on synthetic ones
  cfg.models, cfg.data.n_train, cfg.data.n_test = "linear", 400, 100
  cfg.train.epochs, cfg.train.batch_size = 1, 64
  train_classifiers(cfg, tmp_path / "clf", log=lambda s: None)
  ex = tmp_path / "examples"
  args = nav_config()
  args.update(
      classifier=str(tmp_path / "clf" / "checkpoints" / "linear"),
      envs=2,
      replans=3,
      policy="zero",
      config_from=str(run),
      terrain="tiny_test",
      out=str(tmp_path / "nav.json"),
      resume_dir=str(tmp_path / "resume"),
      examples_dir=str(ex),
  )
  device = {"platform": "cpu"}
  # the bounds beside the planners: judged on the terrain itself (the plumbing is what is tested:
  # the privileged planner takes any checkpoint of the same input shape)
  bounds = args.copy_and_resolve_references()
  bounds.update(
      privileged=args.classifier,
      oracle_relief=0.15,
      naive=False,
      out=str(tmp_path / "bounds" / "nav.json"),
      resume_dir=str(tmp_path / "bounds"),
      examples_dir="",
  )
  nav = lambda c: study.run_and_write(c, policy_by_name(c.policy), device, log=lambda s: None)
  nav(args)
  saved = json.loads((tmp_path / "nav.json").read_text())
  res = saved["results"]
  assert (
      saved["device"] == device
      and saved["config"]["envs"] == 2
      and saved["config"]["cost_scale"] == 0.0
  )
  assert (tmp_path / "nav.png").exists() and (tmp_path / "nav_paths.png").exists()
  assert (
      set(res) == {"naive", "superedge"}
      and res["naive"]["rollouts"] == res["superedge"]["rollouts"] == 2
  )
  assert res["superedge"]["evaluations_per_replan"] > 0 == res["naive"]["evaluations_per_replan"]
  first = {}
  for planner in ("naive", "superedge"):
    f = ex / planner / "chunk_00000.npz"
    with np.load(f) as z:
      first[planner] = {k: z[k] for k in z.files}
    b = dataset.load_examples(ex / planner)
    assert (
        b.label.size > 0
        and set(np.unique(b.label)) <= {0.0, 1.0}
        and b.heights.shape[1:] == (16, 16)
    )
    assert (
        first[planner]["rollout_outcomes"].sum() >= 2
    )  # every env's rollout ended (it has the whole chunk)
    assert np.all(first[planner]["lookahead"] < 4)
  # a re-run takes both records; one whose examples are missing runs again, to the same file
  naive_mtime = (ex / "naive" / "chunk_00000.npz").stat().st_mtime_ns
  (ex / "superedge" / "chunk_00000.npz").unlink()
  nav(args)
  assert (ex / "naive" / "chunk_00000.npz").stat().st_mtime_ns == naive_mtime
  with np.load(ex / "superedge" / "chunk_00000.npz") as z:
    assert z.files == list(first["superedge"])
    for k in z.files:
      np.testing.assert_array_equal(z[k], first["superedge"][k], err_msg=k)
  again = json.loads((tmp_path / "nav.json").read_text())["results"]
  untimed = lambda r: {k: v for k, v in r.items() if not k.startswith(("wall_s", "planning_s"))}
  assert {p: untimed(r) for p, r in again.items()} == {p: untimed(r) for p, r in res.items()}
  # another model's navigation takes the naive record from this resume folder (--naive_from)
  # with its examples, copied from where this run wrote them; its own planner runs
  ex2 = tmp_path / "examples2"
  args2 = nav_config()
  args2.update(
      {
          **args.to_dict(),
          "examples_dir": str(ex2),
          "resume_dir": str(tmp_path / "resume2"),
          "naive_from": str(tmp_path / "resume"),
          "out": str(tmp_path / "nav2.json"),
      }
  )
  nav(args2)
  for planner in ("naive", "superedge"):
    with np.load(ex2 / planner / "chunk_00000.npz") as z:
      assert z.files == list(first[planner])
      for k in z.files:
        np.testing.assert_array_equal(z[k], first[planner][k], err_msg=f"{planner} {k}")
  other = json.loads((tmp_path / "nav2.json").read_text())["results"]
  assert other["naive"] == again["naive"]  # taken, timings and all
  assert untimed(other["superedge"]) == untimed(res["superedge"])
  # the examples read like the collection's datasets (scored by study.evaluate_on: test_pipeline)
  b = dataset.load_labelled(ex / "superedge")
  assert b.label.size == first["superedge"]["label"].size
  got = nav(bounds)
  assert set(got) == {"superedge", "privileged", "oracle"}
  for k in ("success_rate", "fall_rate", "stuck_rate", "evaluations_per_replan"):
    assert got["superedge"][k] == res["superedge"][k]  # the same rollouts and planner
  # every edge judged at every replan on the terrain itself
  assert got["oracle"]["evaluations_per_replan"] == got["oracle"]["graph_edges"]
  assert (tmp_path / "bounds" / "nav_paths.png").exists()
