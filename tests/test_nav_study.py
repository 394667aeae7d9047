"""The staged navigation study under the tiny preset: runs in separate processes, each on a
fresh work folder resuming from the previous run's output folder, give the pooled result of
one uninterrupted run; a run killed inside an env chunk loses that chunk only; the training
stage keeps each seed's checkpoints and resumes between seeds (with a stand-in study: the
main job itself is tested end to end in test_pipeline)."""

import json
import os
import shutil
import subprocess
import sys
import tarfile
import time
from pathlib import Path

import pytest

from superedge_jax.navigation import study as navigation_study
from superedge_studies import nav_study

REPO = Path(__file__).resolve().parents[1]


class Killed(Exception):
  """The stand-in for a run killed inside an env chunk."""


def _config(tmp, work, out, **kw):
  c = nav_study.get_config("tiny")
  c.work_dir, c.out = str(tmp / work), str(tmp / out)
  c.pipeline.compile_cache = str(tmp / "cache")
  # standing robots time out inside the 0.6 s chunk, folding ones fall
  c.pipeline.collect.rollout_timeout_s = 0.5
  c.pipeline.collect.num_envs = 8
  c.pipeline.train_chunks, c.pipeline.test_chunks = 2, 2
  for k, v in kw.items():
    c[k] = v
  return c


def _members(out):
  with tarfile.open(Path(out) / nav_study.STATE) as t:
    return {m.name for m in t.getmembers() if m.isfile()}


def _script(tmp, work, out, *flags):
  env = {**os.environ, "SUPEREDGE_JAX_CACHE": str(tmp / "cache"), "PYTHONPATH": str(REPO)}
  args = [
      sys.executable,
      "-m",
      "experiments.nav_study",
      "--config=experiments/configs/nav_study.py:tiny",
      f"--config.work_dir={tmp / work}",
      f"--config.out={tmp / out}",
      *flags,
  ]
  return subprocess.run(args, cwd=REPO, env=env, capture_output=True, text=True, timeout=900)


def _trained(tmp, work, seeds=(0, 1)):
  """What the training stage leaves, made cheaply: one linear classifier of the tiny preset's
  16 x 16 fields (trained on synthetic ones) as every seed's, the tiny run's config and the
  seeds' test metrics, packed as a run's ``state.tar`` under ``tmp / work``. One checkpoint
  for every seed: the SuperEdge collectors of all seeds are one program (one compile)."""
  from experiments.configs.classifier import get_config
  from superedge_jax.classifier.study import train_classifiers
  from superedge_jax.core.files import write_json

  cfg = get_config()
  cfg.models, cfg.data.n_train, cfg.data.n_test = "linear", 400, 100
  cfg.train.epochs, cfg.train.batch_size, cfg.train.seeds = 1, 64, 1
  train_classifiers(cfg, tmp / "clf", log=lambda s: None)
  state = tmp / "state"
  for seed in seeds:
    shutil.copytree(
        tmp / "clf" / "checkpoints" / "linear", state / "classifiers" / f"seed{seed}" / "linear"
    )
    write_json(
        state / "classifiers" / f"seed{seed}" / "metrics.json", {"linear": {"auc": 0.6, "ap": 0.5}}
    )
  (state / "classifiers" / "config.json").write_text(
      json.dumps(nav_study.get_config("tiny").pipeline.to_dict())
  )
  (tmp / work).mkdir()
  with tarfile.open(tmp / work / nav_study.STATE, "w") as t:
    t.add(state / "classifiers", arcname="classifiers")
  return tmp / work


@pytest.fixture(scope="module")
def whole(tmp_path_factory):
  """The training stage's output, and one uninterrupted run of the other stages from it."""
  from superedge_jax.pipeline.cache import enable_compile_cache

  tmp = tmp_path_factory.mktemp("nav_study")
  enable_compile_cache(str(tmp / "cache"))
  _trained(tmp, "out_b1")
  assert nav_study.StagedRun(_config(tmp, "a", "out_a", resume_from=str(tmp / "out_b1"))).run()
  return tmp


@pytest.mark.slow
def test_separate_processes_resuming_from_each_others_output_give_the_uninterrupted_result(whole):
  tmp = whole
  pooled_a = json.loads((tmp / "out_a" / "pooled.json").read_text())
  assert set(pooled_a) == {"linear"} and set(pooled_a["linear"]) == {"superedge"}
  assert pooled_a["linear"]["superedge"]["seeds"] == [0, 1]
  assert pooled_a["linear"]["superedge"]["summary"]["naive"]["rollouts"] == 4  # 2 seeds x 2 envs
  assert "| superedge | 4 |" in (tmp / "out_a" / "report.md").read_text()
  assert "seed1: test AUC 0.600" in (tmp / "out_a" / "report.md").read_text()
  # a fresh work folder with the training stage's state: navigation stopped by its budget after
  # one env chunk (exit 3), then another fresh folder goes on from that run's output
  r = _script(
      tmp, "b2", "out_b2", f"--config.resume_from={tmp / 'out_b1'}", "--config.time_budget_s=0.001"
  )
  assert r.returncode == 3, r.stdout + r.stderr
  assert "stopped before linear seed 0 naive.1" in r.stdout
  nav = {m for m in _members(tmp / "out_b2") if m.startswith("nav/")}
  assert nav == {"nav/linear/seed0/naive.0.json"}
  # and this process (whose collectors of these settings are compiled) goes on from its output
  lines = []
  c = _config(tmp, "b3", "out_b3", resume_from=str(tmp / "out_b2"))
  assert nav_study.StagedRun(c, log=lines.append).run()
  out = "\n".join(lines)
  assert "resumed from" in out and "env chunk 1/2" not in out.split("naive env chunk 2/2")[0]
  pooled_b = json.loads((tmp / "out_b3" / "pooled.json").read_text())
  assert pooled_b == pooled_a
  log = (tmp / "out_b3" / nav_study.LOG).read_text()
  assert log.index("resumed from") < log.index("stopped before") < log.rindex("every stage done")


@pytest.mark.slow
def test_a_run_killed_inside_an_env_chunk_loses_that_chunk_only(whole, monkeypatch):
  tmp = whole
  calls, real, kill = [], navigation_study.NavigationRun.run_chunk, [3]

  def killed_in_third(self, col, name, c, last):
    calls.append(f"{name}.{c}")
    if len(calls) == kill[0]:
      kill[0] = 0  # one kill
      self.before_chunk(f"{name}.{c}")  # the piece has begun: the state is written, then the kill
      raise Killed
    return real(self, col, name, c, last)

  monkeypatch.setattr(navigation_study.NavigationRun, "run_chunk", killed_in_third)
  with pytest.raises(Killed):
    nav_study.StagedRun(_config(tmp, "c1", "out_c1", resume_from=str(tmp / "out_b1"))).run()
  nav = {m for m in _members(tmp / "out_c1") if m.startswith("nav/")}
  assert nav == {
      "nav/linear/seed0/naive.0.json",
      "nav/linear/seed0/naive.1.json",
      "nav/linear/seed0/naive.json",
  }
  calls.clear()
  assert nav_study.StagedRun(_config(tmp, "c2", "out_c2", resume_from=str(tmp / "out_c1"))).run()
  # the lost chunk, the rest of seed 0, then seed 1
  assert calls == ["superedge.0", "superedge.1", "naive.0", "naive.1", "superedge.0", "superedge.1"]
  assert json.loads((tmp / "out_c2" / "pooled.json").read_text()) == json.loads(
      (tmp / "out_a" / "pooled.json").read_text()
  )


def test_the_training_stage_keeps_each_seeds_checkpoints_and_stops_before_one_that_would_not_fit(
    tmp_path, monkeypatch
):
  from superedge_jax.pipeline import study

  seen = []

  def stand_in(
      p, policy, log=print
  ):  # what run_study leaves that the stage reads: config, checkpoints
    seen.append((p.run_dir, p.train.seed, p.models))
    run = Path(p.run_dir)
    (run / "studies" / "all" / "checkpoints" / "linear").mkdir(parents=True, exist_ok=True)
    (run / "studies" / "all" / "checkpoints" / "linear" / "seed.txt").write_text(str(p.train.seed))
    (run / "config.json").write_text(json.dumps(p.to_dict()))
    time.sleep(0.2)
    return {
        "studies": {"all": {"models": {"linear": {"auc": 0.5 + 0.1 * p.train.seed, "ap": 0.4}}}}
    }

  monkeypatch.setattr(study, "run_study", stand_in)
  c = _config(tmp_path, "w", "o", stages="train", seeds="3,4,5", time_budget_s=0.3)
  assert not nav_study.StagedRun(c).run(
      policy=lambda obs: obs
  )  # 0.2 s a seed: the second one would not fit
  assert [s[1] for s in seen] == [3]
  assert _members(tmp_path / "o") == {
      "classifiers/config.json",
      "classifiers/seed3/metrics.json",
      "classifiers/seed3/linear/seed.txt",
  }
  c.time_budget_s, c.work_dir = 0.0, str(
      tmp_path / "w2"
  )  # a fresh folder, from the first run's output
  c.resume_from = str(tmp_path / "o")
  c.out = str(tmp_path / "o2")
  assert nav_study.StagedRun(c).run(policy=lambda obs: obs)
  assert [s[1] for s in seen] == [3, 4, 5] and all(
      s[2] == "linear" for s in seen
  )  # seed 3 kept, not re-run
  w2 = tmp_path / "w2" / "classifiers"
  assert (w2 / "seed5" / "linear" / "seed.txt").read_text() == "5"
  assert json.loads((w2 / "seed4" / "metrics.json").read_text()) == {
      "linear": {"auc": 0.9, "ap": 0.4}
  }


@pytest.mark.parametrize(
    "key,value,match",
    [
        (
            "stages",
            "train,fly",
            r"config.stages='train,fly': each of \('train', 'navigate', 'pool'\)",
        ),
        ("seeds", "0,0", "repeats a seed"),
        ("seeds", "0,x", "comma list of integers"),
        ("models", "cnn", "each must be one of config.pipeline.models='linear'"),
        ("out", "", "config.out"),
    ],
)
def test_bad_values_name_the_key(tmp_path, key, value, match):
  c = _config(tmp_path, "w", "o")
  c[key] = value
  with pytest.raises(ValueError, match=match):
    nav_study.StagedRun(c)
  with pytest.raises(ValueError, match="config.nav.risk_weight='x'"):
    nav_study.validate(
        _config(
            tmp_path,
            "w",
            "o",
            nav={**_config(tmp_path, "w", "o").nav.to_dict(), "risk_weight": "x"},
        )
    )
