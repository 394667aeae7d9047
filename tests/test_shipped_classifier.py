"""Shipped classifiers by name: a checkpoint folder under the package's assets loads by its
name, navigation takes it (and its run's collection settings) when no classifier is given, and
a name that is neither a folder nor shipped is one clear error."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from superedge_jax.classifier import shipped
from superedge_jax.classifier import train
from superedge_jax.data.batch import unlabelled_batch


@pytest.fixture()
def assets(tmp_path, monkeypatch):
  """A shipped-classifier folder holding one linear model as the default, with a run config."""
  from superedge_jax.pipeline import presets

  root = tmp_path / "classifiers"
  cfg = train.TrainConfig(model="linear")
  ch, na = train.input_dims(cfg.spec)
  params = train.build_model(cfg).init(
      jax.random.key(0), jnp.zeros((1, 16, 16, ch)), jnp.zeros((1, na))
  )["params"]
  ck = train.save_classifier(root / shipped.DEFAULT, params, cfg, grid=16)
  (ck / shipped.RUN_CONFIG).write_text(json.dumps(presets.get_config("cpu_demo").to_dict()))
  monkeypatch.setattr(shipped, "SHIPPED_DIR", root)
  return ck


def test_a_shipped_classifier_loads_by_name_and_predicts(assets):
  assert shipped.names() == [shipped.DEFAULT]
  assert shipped.resolve(shipped.DEFAULT) == assets
  predict, cfg, _ = train.load_classifier(shipped.DEFAULT)
  p = np.asarray(predict(unlabelled_batch(np.zeros((3, 16, 16)), np.ones((3, 16, 16)), np.ones(3))))
  assert cfg.model == "linear" and p.shape == (3,) and np.all((p > 0) & (p < 1))
  direct, _, _ = train.load_classifier(assets)  # the folder itself gives the same model
  q = np.asarray(direct(unlabelled_batch(np.zeros((3, 16, 16)), np.ones((3, 16, 16)), np.ones(3))))
  np.testing.assert_array_equal(p, q)
  with pytest.raises(FileNotFoundError, match=r"no shipped classifier of that name \(shipped: \["):
    train.load_classifier("no_such_model")


def test_navigation_defaults_to_the_shipped_classifier_and_its_run(assets, monkeypatch):
  from superedge_jax.navigation import study

  c = study.get_config()
  cfg = study.config_from_dict(c)  # no classifier given
  assert cfg.classifier == shipped.DEFAULT and cfg.config_from is None
  assert shipped.run_config(shipped.resolve(cfg.classifier)) == assets / shipped.RUN_CONFIG
  monkeypatch.setattr(shipped, "SHIPPED_DIR", assets.parent / "none")  # an install without one
  with pytest.raises(ValueError, match=r"config.classifier: .* \(this install ships none\)"):
    study.config_from_dict(study.get_config())
