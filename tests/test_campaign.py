"""The GPU campaign's smoke run under the tiny preset: a run cut after its first piece and
resumed on a fresh work folder gives the results of one uninterrupted run; the headline file
holds the finished steps' sections only; bad settings end in one error naming the key."""

import json
import os

import pytest

from superedge_studies import campaign

# test_pipeline's stand-in policy, the same function: with the same settings the main job's
# collector is test_pipeline's program (both files run on one worker, see conftest.SHARED)
from test_pipeline import _half_falling


def _config(tmp, work, out, **kw):
  c = campaign.get_config("tiny")
  c.work_dir, c.out = str(tmp / work), str(tmp / out)
  p = c.pipeline  # the tiny main job of test_pipeline: the same collector program
  p.compile_cache = os.environ.get("SUPEREDGE_JAX_CACHE", str(tmp / "cache"))
  p.collect.rollout_timeout_s = 0.5
  p.train_chunks, p.test_chunks = 2, 2
  p.collect.num_envs = 8
  p.test_terrain = p.collect.terrain
  c.curve.sizes = "12,24"
  for k, v in kw.items():
    c[k] = v
  return c


def _figures(res):  # every figure but the stamps and the collection's speed (a wall-clock rate)
  return {
      k: {f: v for f, v in r.items() if f not in ("device", "date", "labelled_edges_per_hour")}
      for k, r in res.items()
  }


@pytest.mark.slow
def test_cut_and_resumed_campaign_gives_the_uninterrupted_result(tmp_path):
  run = lambda c: campaign.Campaign(c, log=lambda s: None, policy=_half_falling).run()
  assert run(_config(tmp_path, "a", "out_a", pieces="main_job,navigate,pool,curve,bound"))
  whole = json.loads((tmp_path / "out_a" / campaign.RESULTS).read_text())
  # navigation: the main job's checkpoint against the naive planner, paired and pooled, with
  # the planner's time per replan read from the first seed's run
  assert _figures({"n": whole.pop("navigate")})["n"] == {"seeds": 1}
  pool = whole.pop("pool")
  name = pool["planner"]
  assert name.startswith("superedge") and pool["baseline"] == "naive"
  assert pool["summary"][name]["rollouts"] == 2 and pool["replan_envs"] == 2
  assert pool["replan_s"] > 0
  nav = json.loads((tmp_path / "out_a" / campaign.HEADLINE).read_text())["navigation"]
  assert nav["paired_per_seed"] == 2 and nav["seeds"] == 1 and nav["replan_s_2"] == pool["replan_s"]
  bound = whole.pop("bound")  # the bound piece: the main job's best model scored beside the bound
  assert set(bound["labels"]) == {"corridor", "blame"} and bound["edges_planned"] > 0
  assert set(bound["labels"]["corridor"]["classifiers"]) == {"observed/linear", "privileged/linear"}
  # cut after the main job, then gone on on a fresh work folder from the output folder alone
  assert run(_config(tmp_path, "b1", "out_b1", pieces="main_job"))
  # cut inside the curve by the budget (before its second row of a model), the rows done so
  # far in the state, then gone on from the state (same work folder: its dataset collected
  # once): no row is lost or run twice
  cut = _config(
      tmp_path, "b2a", "out_b2", pieces="main_job,curve", resume_from=str(tmp_path / "out_b1")
  )
  cut.time_budget_s = 1e-3
  assert not run(cut)
  first = (tmp_path / "out_b2" / campaign.Campaign.LOG).read_text().count("test AUC")
  assert first == 2  # one row per model, then stopped before the next
  assert run(
      _config(
          tmp_path, "b2a", "out_b2", pieces="main_job,curve", resume_from=str(tmp_path / "out_b2")
      )
  )
  resumed = json.loads((tmp_path / "out_b2" / campaign.RESULTS).read_text())
  assert set(resumed) == {"main_job", "curve"} and _figures(resumed) == _figures(whole)
  log = (tmp_path / "out_b2" / campaign.Campaign.LOG).read_text()
  assert "collecting it again" in log and "campaign: main_job done" in log  # b1's log goes on
  assert log.count("campaign: main_job done") == 1  # not run again in b2
  head = json.loads((tmp_path / "out_b2" / campaign.HEADLINE).read_text())
  assert set(head) == {"classifier"}  # navigation and speed not measured: absent, not filled in
  cls = head["classifier"]
  assert {
      "device",
      "date",
      "command",
      "train_edges",
      "best_model",
      "best_auc",
      "best_auc_lookahead_0_1",
      "tree_auc",
      "privileged_auc",
  } <= set(cls)
  assert cls["best_model"] == "linear" and 0 <= cls["best_auc"] <= 1 and cls["train_edges"] > 0
  # nothing left to do: the headline file is written from the earlier runs' results
  pub = tmp_path / "docs" / "gpu_campaign.json"
  assert run(
      _config(
          tmp_path,
          "b3",
          "out_b3",
          pieces="main_job,curve",
          resume_from=str(tmp_path / "out_b2"),
          publish=str(pub),
      )
  )
  assert json.loads(pub.read_text()) == head


def test_campaign_settings_errors_name_the_key(tmp_path):
  with pytest.raises(ValueError, match="config.pieces"):
    campaign.validate(_config(tmp_path, "w", "o", pieces="main_job,fly"))
  c = _config(tmp_path, "w", "o")
  c.out = ""
  with pytest.raises(ValueError, match="config.out"):
    campaign.validate(c)
  with pytest.raises(ValueError, match="config.nav"):
    campaign.validate(
        _config(tmp_path, "w", "o", nav={**campaign.get_config("tiny").nav.to_dict(), "seeds": 2})
    )
  with pytest.raises(ValueError, match="config.preset"):
    campaign.get_config("huge")
  with pytest.raises(ValueError, match="needs main_job"):
    campaign.Campaign(
        _config(tmp_path, "w", "o", pieces="curve"), log=lambda s: None, policy=_half_falling
    ).run()
