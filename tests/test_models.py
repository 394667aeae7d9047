import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from superedge_jax import metrics as ME
from superedge_jax import models as M
from superedge_jax import synthetic as SY
from superedge_jax import train as TR

G = 16


@pytest.fixture(scope="module")
def data():
  kw = dict(grid=G, max_lookahead=1)
  return SY.make_synthetic(jax.random.key(0), 2500, **kw), SY.make_synthetic(jax.random.key(1), 800, **kw)


@pytest.fixture(scope="module")
def trained_cnn(data):
  train, _ = data
  cfg = TR.TrainConfig(model="cnn", epochs=9, learning_rate=2e-3, patience=9, seed=0)
  return cfg, TR.fit(cfg, train)


def _cnn_params(g):
  p = g // 4
  return (9 * 16 + 16) + (9 * 16 * 32 + 32) + (p * p * 32 * 128 + 128) + (128 * 64 + 64) + 65


@pytest.mark.parametrize("name,expected", [
    ("cnn", _cnn_params(G)),
    ("one_conv", (9 * 16 + 16) + ((G // 2) ** 2 * 16 * 128 + 128) + (128 * 64 + 64) + 65),
    ("mlp", (G * G * 128 + 128) + (128 * 64 + 64) + 65),
    ("linear", G * G + 1),
    ("rescnn", None),
])
def test_output_shape_and_parameter_count(name, expected):
  model = M.make_model(name)
  x = jnp.zeros((5, G, G, 2))
  aux = jnp.zeros((5, 1))
  params = model.init(jax.random.key(0), x, aux)["params"]
  out = model.apply({"params": params}, x, aux)
  assert out.shape == (5,)
  if expected is not None:
    assert M.param_count(params) == expected
  else:
    # residual CNN reads the count channel and the distance: changing them changes the output
    x2 = x.at[..., 1].set(1.0)
    assert not np.allclose(model.apply({"params": params}, x2, aux + 1.0), out)


def test_paper_models_ignore_count_channel():
  model = M.make_model("cnn")
  x = jax.random.normal(jax.random.key(0), (3, G, G, 2))
  params = model.init(jax.random.key(1), x, jnp.zeros((3, 1)))["params"]
  a = model.apply({"params": params}, x, jnp.zeros((3, 1)))
  b = model.apply({"params": params}, x.at[..., 1].set(5.0), jnp.ones((3, 1)))
  np.testing.assert_allclose(a, b)


def test_cnn_learns_rule_and_beats_variance_baseline(data, trained_cnn):
  _, test = data
  cfg, res = trained_cnn
  x, aux = TR.make_inputs(test, cfg.spec)
  logits = TR.predict_outputs(M.make_model("cnn"), res.params, x, aux)
  auc = ME.evaluate(test.label, logits)["auc"]
  var_auc = ME.evaluate(test.label, M.variance_score(test.heights, test.counts))["auc"]
  assert auc >= 0.95, auc
  assert auc > var_auc + 0.05, (auc, var_auc)
  losses = [h["train_loss"] for h in res.history]
  assert losses[-1] < 0.7 * losses[0]
  assert res.examples_per_s > 0


def test_checkpoint_round_trip_identical_predictions(tmp_path, data, trained_cnn):
  _, test = data
  cfg, res = trained_cnn
  path = TR.save_classifier(tmp_path / "clf", res.params, cfg, {"grid": G})
  predict, cfg2, _ = TR.load_classifier(path)
  assert cfg2 == cfg
  x, aux = TR.make_inputs(test, cfg.spec)
  ref = jax.nn.sigmoid(TR.predict_outputs(M.make_model("cnn"), res.params, x, aux))
  np.testing.assert_array_equal(np.asarray(predict(test)), np.asarray(ref))


def test_corrupted_or_missing_checkpoint_names_the_file(tmp_path, trained_cnn):
  cfg, res = trained_cnn
  with pytest.raises(FileNotFoundError, match="classifier.json"):
    TR.load_classifier(tmp_path / "nothing")
  path = TR.save_classifier(tmp_path / "clf", res.params, cfg, {"grid": G})
  (path / "classifier.json").write_text("{not json")
  with pytest.raises(ValueError, match="classifier.json is corrupt"):
    TR.load_classifier(path)


def test_deterministic_for_a_seed_and_regression_loss(data):
  train, _ = data
  small = jax.tree.map(lambda a: a[:600], train)
  cfg = TR.TrainConfig(model="linear", epochs=3, batch_size=64, seed=3)
  a, b = TR.fit(cfg, small), TR.fit(cfg, small)
  for x, y in zip(jax.tree.leaves(a.params), jax.tree.leaves(b.params)):
    np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
  c = TR.fit(TR.TrainConfig(model="linear", epochs=3, batch_size=64, seed=4), small)
  assert not np.allclose(np.asarray(c.params["Dense_0"]["kernel"]), np.asarray(a.params["Dense_0"]["kernel"]))
  reg = TR.fit(TR.TrainConfig(model="mlp", loss="mse", epochs=4, batch_size=64, pos_weight="none"), small)
  assert reg.history[-1]["train_loss"] < reg.history[0]["train_loss"]


def test_bad_train_config_rejected():
  with pytest.raises(ValueError, match="unknown model 'vgg'"):
    TR.TrainConfig(model="vgg").validate()
  with pytest.raises(ValueError, match="loss"):
    TR.TrainConfig(loss="hinge").validate()
  with pytest.raises(ValueError, match="val_fraction"):
    TR.TrainConfig(val_fraction=1.5).validate()


def test_study_trains_and_evaluates_from_config(tmp_path, monkeypatch):
  from experiments.configs.classifier import get_config
  from superedge_jax.classifier_study import evaluate_classifiers, train_classifiers
  cfg = get_config()
  cfg.models = "linear,mlp"
  cfg.data.n_train, cfg.data.n_test = 600, 300
  cfg.train.epochs, cfg.train.batch_size = 2, 64
  train_classifiers(cfg, tmp_path, log=lambda s: None)
  summary = evaluate_classifiers(cfg, tmp_path, log=lambda s: None)
  assert set(summary["models"]) == {"linear", "mlp", "variance"}
  for f in ("metrics.json", "train_metrics.json", "figures/roc_pr.png", "figures/variance_hist.png",
            "figures/gallery.png", "figures/auc_vs_lookahead.png"):
    assert (tmp_path / f).exists(), f
  details = json.loads((tmp_path / "metrics.json").read_text())["details"]
  assert set(details["mlp"]["by_lookahead"]) == {"0", "1", "2", "3", "4"}
  # a re-run on the same data and config keeps the trained models (an interrupted study resumes)
  logs, fits = [], []
  real_fit = TR.fit

  def counting_fit(c, *a, **k):
    fits.append(c.model)
    return real_fit(c, *a, **k)

  monkeypatch.setattr(TR, "fit", counting_fit)
  before = json.loads((tmp_path / "train_metrics.json").read_text())
  again = train_classifiers(cfg, tmp_path, log=logs.append)
  assert fits == [] and sum(m.startswith("kept") for m in logs) == 2
  assert again == before
  cfg.train.epochs = 3                      # another config: trained again
  train_classifiers(cfg, tmp_path, log=logs.append)
  assert fits == ["linear", "mlp"]
  cfg.data.n_train = 500                    # other data, same config: trained again
  train_classifiers(cfg, tmp_path, log=logs.append)
  assert fits == ["linear", "mlp"] * 2
  cfg.models = "linear,vgg"
  with pytest.raises(ValueError, match="config.models: unknown model 'vgg'"):
    train_classifiers(cfg, tmp_path)
  cfg.models = "linear"
  cfg.train.label = "fall"                  # falls only: needs a collected dataset's outcomes
  with pytest.raises(ValueError, match="train.label='fall' needs data.source='dataset'"):
    train_classifiers(cfg, tmp_path)
