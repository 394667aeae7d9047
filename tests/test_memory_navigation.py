"""The memory study as a step list: each memory's main job and navigation are steps with their
own settings, a re-run skips them, and a changed navigation setting is refused, naming it."""

import json

import pytest

from superedge_studies import memory_navigation


def _fakes(monkeypatch, calls):
  def main_job(pc, folder):
    calls.append(("main", pc.memory.policy, folder.name))
    (folder / "config.json").write_text(json.dumps(pc.to_dict()))

  def navigate(c, run, folder):
    memory = json.loads((run / "config.json").read_text())["memory"]["policy"]
    calls.append(("nav", memory, folder.name))
    p = {"ring": 0.1, "voxel": 0.05}[memory]
    return {
        "naive": {"fall_rate": 0.3},
        "superedge": {"fall_rate": p, "risk_weight": c.nav.risk_weight},
    }

  monkeypatch.setattr(memory_navigation, "main_job", main_job)
  monkeypatch.setattr(memory_navigation, "navigate", navigate)


def test_each_memory_is_a_main_job_and_a_navigation_and_a_rerun_skips_them(tmp_path, monkeypatch):
  calls = []
  _fakes(monkeypatch, calls)
  c = memory_navigation.get_config("tiny")
  c.root = str(tmp_path)
  names = [s.name for s in memory_navigation.step_list(c)]
  assert names == ["main_ring", "nav_ring", "main_voxel", "nav_voxel", "compare"]
  res = memory_navigation.run(c, log=lambda m: None)
  assert [x[:2] for x in calls] == [
      ("main", "ring"),
      ("nav", "ring"),
      ("main", "voxel"),
      ("nav", "voxel"),
  ]
  assert all(x[2].startswith(".") for x in calls)  # each step writes into its temporary folder
  assert res["compare"]["voxel"]["superedge"]["fall_rate"] == 0.05
  assert json.loads((tmp_path / "compare" / "compare.json").read_text()) == res["compare"]
  memory_navigation.run(c, log=lambda m: None)
  assert len(calls) == 4  # nothing made again
  c.nav.risk_weight = "4"
  with pytest.raises(ValueError, match=r"step 'nav_ring': .* \(config\.nav\.risk_weight\)"):
    memory_navigation.run(c, log=lambda m: None)
  assert "classifier" not in c.nav and "resume_dir" not in c.nav  # each memory's own
