"""The main job end to end on the tiny preset, and its start-up validation."""

import json
import os
import subprocess
import sys

import jax.numpy as jnp
import pytest

from superedge_jax.pipeline import presets, study

FOLD = jnp.array([0, 1, -1, 0, 1, -1, 0, -1, 1, 0, -1, 1], jnp.float32) * 6.0


def _half_falling(obs):
  """Stand-in policy (the test never needs a trained one): a robot whose tracker asks it to
  turn left folds its legs and falls, the others stand (and
  so never turn), so both classes occur."""
  return jnp.where(obs[-1] > 0.1, FOLD, 0.0)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
  """One finished tiny main-job run (the test set on the training terrains, other keys: the
  study reuses the training collector instead of compiling a second one)."""
  tmp_path = tmp_path_factory.mktemp("tiny")
  c = presets.get_config("tiny")
  c.run_dir = str(tmp_path / "run")
  c.compile_cache = str(tmp_path / "cache")
  # standing robots time out inside the 0.6 s chunk, folding ones fall
  c.collect.rollout_timeout_s = 0.5
  c.train_chunks, c.test_chunks = 2, 2
  c.collect.num_envs = 8
  c.test_terrain = c.collect.terrain
  c.ceiling = True  # the same models on the terrain's own heights beside the observed ones
  lines = []
  m = study.run_study(c, policy=_half_falling, log=lines.append)
  return tmp_path, c, m, lines


@pytest.mark.slow
def test_tiny_pipeline_writes_every_artifact(tiny):
  tmp_path, c, m, lines = tiny
  run = tmp_path / "run"
  for rel in (
      "config.json",
      "dataset_summary.json",
      "metrics.json",
      "report.md",
      "dataset/train/chunk_00000.npz",
      "dataset/test/chunk_00001.npz",
      "studies/all/metrics.json",
      "studies/all/figures/roc_pr.png",
      "studies/all/figures/auc_vs_lookahead.png",
      "studies/all/figures/auc_vs_distance.png",
      "studies/all/checkpoints/linear",
  ):
    assert (run / rel).exists(), rel
  assert m["video"]["path"] is None or (run / m["video"]["path"]).stat().st_size > 0
  if m["video"]["path"] is not None:  # chunk 0's first robot, its first 0.4 s (samples of 0.1 s)
    from PIL import Image

    frames = [int(l.split(": ")[-1].split()[0]) for l in lines if l.startswith("video: rendering")]
    assert len(frames) == c.video.robots == 1 and 1 <= frames[0] <= c.video.seconds / 0.1 + 1
    assert Image.open(run / m["video"]["path"]).n_frames == frames[0]
  summary = json.loads((run / "dataset_summary.json").read_text())
  assert 0 < summary["train"]["positive_fraction"] < 1
  report = (run / "report.md").read_text()
  assert "AUC" in report and "linear" in report and "look-ahead" in report.lower()
  assert "AUC by robot-to-edge distance" in report
  # the model to use, chosen on validation, with its checkpoint and the navigate command
  assert "## What to use" in report and "validation AUC" in report
  assert (
      f"experiments.navigate --config.classifier={run / 'studies/all/checkpoints/linear'}" in report
  )
  assert lines[-1].startswith("superedge: report at ") and str(run / "report.md") in lines[-1]
  assert set(m["studies"]["all"]["models"]) == {"linear", "variance", "lookahead", "tree"}
  assert "AUC [95% CI]" in report and "tree (baseline)" in report
  priv = m["studies"]["all"]["privileged"]
  assert (
      set(priv["models"]) == {"linear", "variance", "lookahead", "tree"}
      and priv["n_test"] == m["studies"]["all"]["n_test"]
  )
  assert (run / "studies/all/privileged/checkpoints/linear").exists()
  assert "The ceiling" in report and "| linear | " in report.split("The ceiling")[1]
  # a re-run resumes (every chunk and model is on disk) and still reports what the chunks cost
  first = m["timings"]["collection_chunks_s"]
  assert 0 < first <= m["timings"]["collection_s"]
  # (the GIF off, and with it the joint traces: the same examples, so the chunks still count)
  c.video.enabled, c.collect.trace = False, False
  m2 = study.run_study(c, policy=_half_falling, log=lines.append)
  assert m2["timings"]["collection_chunks_s"] == pytest.approx(first)
  assert m2["timings"]["collection_s"] < first
  assert m2["studies"]["all"]["models"]["linear"]["auc"] == pytest.approx(
      m["studies"]["all"]["models"]["linear"]["auc"]
  )
  assert "collection_chunks" in (run / "report.md").read_text()
  # other collection settings on the same chunks: an error before any work
  c.memory.policy = "voxel"
  with pytest.raises(ValueError, match=r"memory.policy: 'ring' there, 'voxel' now"):
    study.run_study(c, policy=_half_falling, log=lines.append)
  c.memory.policy = "ring"
  # evaluating the finished run again (after an evaluation change) gives the same scores and
  # keeps the run's timings; a folder that is not a finished run is named in the error
  (run / "report.md").unlink()
  m3 = study.reevaluate(run, log=lines.append)
  assert m3["studies"]["all"]["models"]["linear"]["auc"] == pytest.approx(
      m2["studies"]["all"]["models"]["linear"]["auc"]
  )
  assert (
      m3["timings"] == m2["timings"]
      and m3["studies"]["all"]["train"] == m2["studies"]["all"]["train"]
  )
  assert "AUC by robot-to-edge distance" in (run / "report.md").read_text()
  with pytest.raises(FileNotFoundError, match="not a finished study run"):
    study.reevaluate(tmp_path / "cache")
  # the run's classifiers scored on another dataset folder (here its own test set: the same
  # scores), written elsewhere; the run's metrics stay
  m4 = study.evaluate_on(run, run / "dataset" / "test", tmp_path / "on_test", log=lines.append)
  assert m4["models"]["linear"]["auc"] == pytest.approx(
      m3["studies"]["all"]["models"]["linear"]["auc"]
  )
  assert (tmp_path / "on_test" / "metrics.json").exists() and (
      tmp_path / "on_test" / "figures" / "roc_pr.png"
  ).exists()
  assert json.loads((run / "metrics.json").read_text())["studies"] == m3["studies"]
  with pytest.raises(ValueError, match="study 'nope' is not one of"):
    study.evaluate_on(run, run / "dataset" / "test", tmp_path / "x", study="nope")
  (tmp_path / "empty").mkdir()
  with pytest.raises(FileNotFoundError, match="empty holds no dataset chunks"):
    study.evaluate_on(run, tmp_path / "empty", tmp_path / "x")


@pytest.mark.slow
def test_on_policy_rounds_train_on_the_planners_own_edges_and_resume(tiny):
  from superedge_jax.data import dataset
  from superedge_studies import on_policy

  tmp_path, c, _, _ = tiny
  oc = on_policy.get_config("tiny")
  oc.run, oc.model, oc.rounds, oc.epochs, oc.out = (
      str(tmp_path / "run"),
      "linear",
      1,
      1,
      str(tmp_path / "op"),
  )
  oc.nav.terrain = oc.collect.terrain = (
      c.collect.terrain
  )  # one SuperEdge program for collecting and navigating
  lines = []
  rows = on_policy.run(oc, log=lines.append, policy=_half_falling)
  out = tmp_path / "op"
  assert [r["round"] for r in rows] == [0, 1]
  own = dataset.chunk_paths(out / "round_1" / "examples" / "superedge")
  union = dataset.chunk_paths(out / "round_1" / "union")
  assert own and len(union) == len(
      dataset.chunk_paths(tmp_path / "run" / "dataset" / "train")
  ) + len(own)
  n_own = len(dataset.load_field(out / "round_1" / "examples" / "superedge", "label"))
  assert rows[1]["train_examples"] == rows[0]["train_examples"] + n_own > rows[0]["train_examples"]
  assert (out / "round_1" / "studies" / "all" / "checkpoints" / "linear").exists()
  for (
      r
  ) in (
      rows
  ):  # the planner's own edges on the navigation terrain, scored where they hold both classes
    assert r["own_edges"]["n"] > 0 and (r["own_edges"]["auc"] is None) == (
        r["own_edges"]["positives"] in (0, 1)
    )
    assert (
        0 <= r["falls"] <= 1 and r["naive_falls"] == rows[0]["naive_falls"]
    )  # one naive run for every round
  saved = json.loads((out / "rounds.json").read_text())
  assert (
      saved["rounds"] == json.loads(json.dumps(rows))
      and (out / "rounds.md").read_text().count("\n| ") == 3
  )
  again = []  # everything is on disk: nothing runs again
  assert on_policy.run(oc, log=again.append, policy=_half_falling) == rows
  assert not any("env chunk" in s or s.startswith("trained") for s in again), again
  oc.model = "cnn"
  with pytest.raises(ValueError, match="config.model='cnn' must be one of the run's models"):
    on_policy.run(oc)


def test_the_collection_sections_are_the_dataclass_defaults():
  """One source of the collection defaults: every config section holds every field of its
  dataclass at its default (the main job's chunk size aside), and converts back to it."""
  import dataclasses
  from superedge_jax.rollout import collect

  c, d = presets.collect_sections(), collect.CollectConfig()
  assert set(c) == {"collect", *collect.SECTIONS}
  for name, cls in collect.SECTIONS.items():
    assert dict(c[name]) == dataclasses.asdict(getattr(d, name)), name
  assert set(c.collect) == {f.name for f in dataclasses.fields(d)} - set(collect.SECTIONS)
  assert collect.config_from_dict(c) == dataclasses.replace(d, num_envs=16, replans_per_chunk=30)
  saved = json.loads(json.dumps(c.to_dict()))  # as a run's config.json holds them (tuples as lists)
  assert collect.config_from_dict(saved) == collect.config_from_dict(c)


@pytest.mark.parametrize(
    "key, value, match",
    [
        ("edges.half_side", -1.0, "half_side"),
        ("collect.num_envs", 0, "num_envs"),
        ("edges.grid", 200, "edges.grid"),
        ("collect.lidar_every", 7, "lidar_every"),
        ("train_chunks", 0, "train_chunks"),
        ("train.label", "crash", "train.label"),
        ("models", "cnn,vgg", "unknown model 'vgg'"),
        ("models", " , ", "config.models is empty"),
        ("train.target", "speed", "train.target must be one of"),
        ("train.target", "energy", "needs config.train.loss='mse'"),
        ("video.robots", 9, r"video.robots must be 1 .. config.collect.num_envs \(8\)"),
        ("video.seconds", 0.0, "video.seconds must be > 0"),
        ("collect.trace", False, r"needs config.collect.trace=True"),
    ],
)
def test_bad_values_fail_at_start(key, value, match):
  c = presets.get_config("tiny")
  sec, _, name = key.rpartition(".")
  (c[sec] if sec else c)[name] = value
  with pytest.raises(ValueError, match=match):
    study.validate(c)


@pytest.mark.parametrize(
    "argv, expected",
    [
        (
            [
                "experiments.ablations",
                "--config=experiments/configs/ablations.py:tiny",
                "--config.pipeline.collect.envs=3",
            ],
            "ablations: error: unknown config key 'pipeline.collect.envs': config.pipeline.collect has keys "
            "control_per_replan, end_without_route, lidar_every",
        ),
        (
            ["experiments.dataset_summary", "--config.pth=x"],
            "dataset_summary: error: unknown config key 'pth': config " "has keys path",
        ),
        # a known key parses, and the script runs to its own check of the value
        (
            ["experiments.dataset_summary", "--config.path=/nonexistent"],
            "dataset_summary: error: dataset /nonexistent " "does not exist",
        ),
    ],
)
def test_a_scripts_unknown_config_key_ends_it_in_one_line(argv, expected):
  env = dict(os.environ, JAX_PLATFORMS="cpu")
  r = subprocess.run(
      [sys.executable, "-m", *argv],
      capture_output=True,
      text=True,
      env=env,
      cwd=os.path.dirname(os.path.dirname(__file__)),
  )
  assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr  # every script's usage exit
  assert r.stderr.strip().splitlines()[-1].startswith(expected), r.stderr


def test_unknown_override_names_the_key(tmp_path):
  env = dict(os.environ, JAX_PLATFORMS="cpu")
  r = subprocess.run(
      [
          sys.executable,
          "-m",
          "experiments.pipeline",
          "--config=experiments/configs/pipeline.py:tiny",
          "--config.collect.bogus_key=1",
          f"--config.run_dir={tmp_path}",
      ],
      capture_output=True,
      text=True,
      env=env,
      cwd=os.path.dirname(os.path.dirname(__file__)),
  )
  assert r.returncode != 0
  assert "bogus_key" in r.stderr


def test_presets_are_cpu_demo_and_the_keys_they_change_and_training_has_one_source():
  """Every preset is cpu_demo's config with the keys PRESET_CHANGES names changed, nothing else;
  the train and spec sections are the classifier study's (TrainConfig's and InputSpec's
  defaults but the study's shorter run), in the main job's and the classifier script's configs."""
  import dataclasses

  from superedge_jax.classifier import study as classifier_study
  from superedge_jax.classifier import encoding as classifier_encoding
  from superedge_jax.classifier import train
  from superedge_jax.pipeline.cli import load_config

  base = presets.get_config("cpu_demo")
  for name in presets.PRESETS:
    got = {k for k, _, _ in study.config_changes(base, presets.get_config(name))}
    assert got == set(presets.PRESET_CHANGES[name]) | (
        {"preset", "run_dir"} if name != "cpu_demo" else set()
    ), name
  clf = load_config("experiments/configs/classifier.py")
  for c in (base, clf):
    assert (
        c.train.to_dict() == classifier_study.training_sections().train.to_dict()
        and c.spec.to_dict() == dataclasses.asdict(classifier_encoding.InputSpec())
    )
  made = classifier_study.train_config(base, "cnn")
  assert (
      dataclasses.replace(
          made, **{k: getattr(train.TrainConfig(), k) for k in classifier_study.STUDY_TRAINING}
      )
      == train.TrainConfig()
  )
  assert (made.epochs, made.learning_rate) == (
      classifier_study.STUDY_TRAINING["epochs"],
      classifier_study.STUDY_TRAINING["learning_rate"],
  )


def test_the_gifs_log_line_says_whether_its_call_compiles(tmp_path):
  import concurrent.futures
  import types

  from superedge_jax.pipeline import render

  def stop(key):  # the line is written before the chunk runs: end the GIF there
    raise render.RenderUnavailable("no renderer in this test")

  def line(compiled: int, compiling=None):
    jitted = types.SimpleNamespace(_cache_size=lambda: compiled)
    col = types.SimpleNamespace(compiling=compiling, run_chunk_with=jitted, run_chunk=stop)
    lines = []
    # no kept chunk (a resumed run): the GIF runs training chunk 0 again
    out = study._video(presets.get_config("tiny"), col, {}, tmp_path, lines.append)
    assert out["path"] is None and lines[-1] == "video skipped: no renderer in this test"
    return lines[0]

  tail = (
      " training chunk 0 again for the joint traces of its first 1 robots"
      " (the chunk's file is from an earlier run)"
  )
  assert line(0) == "video: compiling and running" + tail  # compile_ahead off, first call
  assert line(1) == "video: running" + tail  # compiled by an earlier call of this process
  job = concurrent.futures.Future()
  assert line(0, job) == "video: waiting for the compile of" + tail  # compile_ahead, compiling
  job.set_result(None)
  assert line(0, job) == "video: running" + tail


def test_the_gif_keeps_chunk_0s_first_robots_on_the_host():
  import jax
  import numpy as np

  first = {}
  keep = study._keep_first(first, 2)
  edges = {"a": jnp.arange(12.0).reshape(4, 3)}
  samples = jnp.arange(8).reshape(4, 2)
  lab = jnp.array([1, 0, 1, 1])
  keep(1, "key1", edges, samples, lab)  # another chunk: nothing kept
  assert first == {}
  keep(0, "key0", edges, samples, lab)
  key, e, s, l = first["chunk"]
  assert key == "key0" and isinstance(s, np.ndarray) and isinstance(e["a"], np.ndarray)
  np.testing.assert_array_equal(e["a"], np.arange(6.0).reshape(2, 3))
  np.testing.assert_array_equal(s, [[0, 1], [2, 3]])
  np.testing.assert_array_equal(l, [1, 0])
  assert jax.tree.structure((e, s, l)) == jax.tree.structure((edges, samples, lab))


def test_the_gif_runs_in_a_thread_beside_the_classifiers_only_with_video_background(monkeypatch):
  import threading

  ran = []

  def fake_video(c, col, first, run, log):
    ran.append(threading.current_thread().name)
    started.set()
    gate.wait(5)  # still running while the caller goes on (the classifiers' training)
    return {"path": "rollouts.gif", "steps": first["steps"]}

  monkeypatch.setattr(study, "_video", fake_video)
  c = presets.get_config("cpu_demo")
  assert c.video.background and not presets.get_config("tiny").video.background
  gate, started, timings = threading.Event(), threading.Event(), {}
  result = study._start_video(c, object(), {"steps": 3}, None, print, timings)
  assert started.wait(5)  # the thread starts on its own, before its result is asked for
  assert ran[0].startswith("gif") and "video_s" not in timings
  gate.set()
  assert result() == {"path": "rollouts.gif", "steps": 3} and timings["video_s"] >= 0
  # in the foreground, the GIF runs when its result is asked for, in the caller's thread
  c.video.background, ran[:], timings = False, [], {}
  result = study._start_video(c, object(), {"steps": 3}, None, print, timings)
  assert not ran
  assert result()["steps"] == 3 and ran == [threading.current_thread().name]
  # no collector (GIF disabled or no renderer): nothing runs, no time
  timings = {}
  assert study._start_video(c, None, {}, None, print, timings)() is None
  assert timings == {"video_s": 0.0}


@pytest.mark.slow
def test_the_tiny_preset_finishes_as_documented(tmp_path):
  """``superedge --config=experiments/configs/pipeline.py:tiny`` as a user runs it: both classes
  in its training and test sets, every stage to the report, exit status 0."""
  from pathlib import Path

  run = tmp_path / "run"
  r = subprocess.run(
      [
          sys.executable,
          "-m",
          "experiments.pipeline",
          "--config=experiments/configs/pipeline.py:tiny",
      ]
      + [f"--config.run_dir={run}", f"--config.compile_cache={tmp_path / 'cache'}"],
      cwd=Path(__file__).resolve().parents[1],
      env={**os.environ, "JAX_PLATFORMS": "cpu"},
      capture_output=True,
      text=True,
      timeout=1200,
  )
  assert r.returncode == 0, r.stderr[-2000:]
  summary = json.loads((run / "dataset_summary.json").read_text())
  for split in ("train", "test"):
    assert 0 < summary[split]["positive_fraction"] < 1, summary[split]
  assert (run / "report.md").exists() and "linear" in (run / "report.md").read_text()


def test_the_gifs_legend_names_every_colour():
  import numpy as np

  from superedge_jax.pipeline import render

  strip = render.legend_strip(640)
  assert strip.shape == (22, 640, 3) and strip.dtype == np.uint8
  pixels = {tuple(p) for p in strip.reshape(-1, 3)}
  assert all(rgb in pixels for rgb, _ in render.LEGEND)  # a swatch of each colour
  assert [name for _, name in render.LEGEND][-1] == "goal"


def test_a_finished_runs_gif_is_not_drawn_again_under_the_same_settings(tmp_path):
  import types

  from superedge_jax.core.files import write_json

  def never(key):
    raise AssertionError("the chunk ran again")

  jitted = types.SimpleNamespace(_cache_size=lambda: 1)
  col = types.SimpleNamespace(compiling=None, run_chunk=never, run_chunk_with=jitted)
  c = presets.get_config("tiny")
  (tmp_path / "rollouts.gif").write_bytes(b"GIF89a")
  write_json(tmp_path / "rollouts.gif.json", c.video.to_dict())
  lines = []
  out = study._video(c, col, {}, tmp_path, lines.append)
  assert out["path"] == "rollouts.gif" and lines == [
      "video: rollouts.gif is there from an earlier run with the same settings; not drawn again"
  ]
  c.video.robots = 2  # other settings: drawn again (here: the chunk runs, and this test stops it)
  with pytest.raises(AssertionError, match="the chunk ran again"):
    study._video(c, col, {}, tmp_path, lambda m: None)
