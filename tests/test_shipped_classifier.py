"""Shipped classifiers by name: a checkpoint folder under the package's assets loads by its
name, navigation takes it (and its run's collection settings) when no classifier is given, and
a name that is neither a folder nor shipped is one clear error."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from superedge_jax.classifier import shipped
from superedge_jax.classifier import checkpoints as classifier_checkpoints
from superedge_jax.classifier import encoding as classifier_encoding
from superedge_jax.classifier import train
from superedge_jax.data.batch import unlabelled_batch


@pytest.fixture()
def assets(tmp_path, monkeypatch):
  """A shipped-classifier folder holding one linear model as the default, with a run config."""
  from superedge_jax.pipeline import presets

  root = tmp_path / "classifiers"
  cfg = train.TrainConfig(model="linear")
  ch, na = classifier_encoding.input_dims(cfg.spec)
  params = train.build_model(cfg).init(
      jax.random.key(0), jnp.zeros((1, 16, 16, ch)), jnp.zeros((1, na))
  )["params"]
  ck = classifier_checkpoints.save_classifier(root / shipped.DEFAULT, params, cfg, grid=16)
  (ck / shipped.RUN_CONFIG).write_text(json.dumps(presets.get_config("cpu_demo").to_dict()))
  monkeypatch.setattr(shipped, "SHIPPED_DIR", root)
  return ck


def test_a_shipped_classifier_loads_by_name_and_predicts(assets):
  assert shipped.names() == [shipped.DEFAULT]
  assert shipped.resolve(shipped.DEFAULT) == assets
  predict, cfg, _ = classifier_checkpoints.load_classifier(shipped.DEFAULT)
  p = np.asarray(predict(unlabelled_batch(np.zeros((3, 16, 16)), np.ones((3, 16, 16)), np.ones(3))))
  assert cfg.model == "linear" and p.shape == (3,) and np.all((p > 0) & (p < 1))
  direct, _, _ = classifier_checkpoints.load_classifier(
      assets
  )  # the folder itself gives the same model
  q = np.asarray(direct(unlabelled_batch(np.zeros((3, 16, 16)), np.ones((3, 16, 16)), np.ones(3))))
  np.testing.assert_array_equal(p, q)
  with pytest.raises(FileNotFoundError, match=r"no shipped classifier of that name \(shipped: \["):
    classifier_checkpoints.load_classifier("no_such_model")


def test_navigation_defaults_to_the_shipped_classifier_and_its_run(assets, monkeypatch):
  from superedge_jax.navigation import study

  c = study.get_config()
  cfg = study.config_from_dict(c)  # no classifier given
  assert cfg.classifier == shipped.DEFAULT and cfg.config_from is None
  assert shipped.run_config(shipped.resolve(cfg.classifier)) == assets / shipped.RUN_CONFIG
  monkeypatch.setattr(shipped, "SHIPPED_DIR", assets.parent / "none")  # an install without one
  with pytest.raises(ValueError, match=r"config.classifier: .* \(this install ships none\)"):
    study.config_from_dict(study.get_config())


def test_a_checkpoint_carries_its_collection_settings_and_navigation_builds_inputs_from_them(
    tmp_path,
):
  """The classifier study saves the main job's collection sections in each checkpoint; navigation
  without config_from builds the classifier's input from them (a world-frame model gets world
  frame patches), and a config_from whose input settings differ is one error naming the key."""
  from superedge_jax.classifier import study
  from superedge_jax.navigation import study as nav_study
  from superedge_jax.pipeline import presets

  run = presets.get_config("paper")  # world-frame patches, the lidar alone
  extra = study.collection_settings(run)
  assert extra["collection"]["edges"]["frame"] == "world"
  assert study.collection_settings(run.train) == {}  # a config without collection sections
  cfg = train.TrainConfig(model="linear")
  ch, na = classifier_encoding.input_dims(cfg.spec)
  params = train.build_model(cfg).init(
      jax.random.key(0), jnp.zeros((1, 16, 16, ch)), jnp.zeros((1, na))
  )["params"]
  ck = classifier_checkpoints.save_classifier(tmp_path / "ck", params, cfg, grid=16, extra=extra)
  own = shipped.collection_of(ck)
  assert own.edges.frame == "world" and own.sensors == "lidar"
  nav = nav_study.NavigationConfig(classifier=str(ck), envs=4)
  got = nav_study.collect_config(nav, own)
  assert got.edges == own.edges and got.sensors == "lidar" and got.num_envs == 4
  (tmp_path / "same.json").write_text(json.dumps(run.to_dict()))
  same = nav_study.collect_config(
      nav_study.NavigationConfig(
          classifier=str(ck), envs=4, config_from=str(tmp_path / "same.json")
      ),
      own,
  )
  assert same == got
  (tmp_path / "demo.json").write_text(json.dumps(presets.get_config("cpu_demo").to_dict()))
  other = nav_study.NavigationConfig(
      classifier=str(ck), envs=4, config_from=str(tmp_path / "demo.json")
  )
  with pytest.raises(ValueError, match=r"config_from: collect.sensors is 'both' there and 'lidar'"):
    nav_study.collect_config(other, own)
  bare = classifier_checkpoints.save_classifier(tmp_path / "bare", params, cfg, grid=16)
  assert shipped.collection_of(bare) is None  # saved without them: the defaults


def test_the_shipped_gpu_classifier_loads_on_a_cpu_and_tells_flat_from_a_step():
  """The package's own classifier (trained on a GPU): restored on this CPU whatever the device
  it was saved from, self-describing (its collection settings), navigation's default; a flat
  observed patch scores low and a 0.35 m step across the edge high, near and far."""
  assert shipped.DEFAULT in shipped.names()
  predict, cfg, _ = classifier_checkpoints.load_classifier(shipped.DEFAULT)
  own = shipped.collection_of(shipped.DEFAULT)
  assert own is not None and own.edges.grid == 16 and own.sensors == "both"
  g = 16
  flat, step = np.zeros((2, g, g)), np.zeros((2, g, g))
  step[:, :, g // 2 :] = 0.35
  counts, dist = np.full((2, g, g), 4.0), np.array([0.5, 3.0])
  p_flat = np.asarray(predict(unlabelled_batch(flat, counts, dist)))
  p_step = np.asarray(predict(unlabelled_batch(step, counts, dist)))
  assert cfg.model == "rescnn" and np.all(p_flat < 0.05) and np.all(p_step > 0.5), (p_flat, p_step)
