import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from superedge_jax.classifier import metrics
from superedge_jax.classifier import models
from superedge_jax.data import synthetic
from superedge_jax.classifier import checkpoints as classifier_checkpoints
from superedge_jax.classifier import encoding as classifier_encoding
from superedge_jax.classifier import train as classifier_train

G = 16


@pytest.fixture(scope="module")
def data():
  kw = dict(grid=G, max_lookahead=1)
  return synthetic.make_synthetic(jax.random.key(0), 2500, **kw), synthetic.make_synthetic(
      jax.random.key(1), 800, **kw
  )


@pytest.fixture(scope="module")
def trained_cnn(data):
  train, _ = data
  # the paper's input (the synthetic rule is in the heights alone; the masked input's extra
  # channels learn it more slowly: 0.90 against 0.975 test AUC after these 9 epochs)
  cfg = classifier_train.TrainConfig(
      model="cnn",
      epochs=9,
      learning_rate=2e-3,
      patience=9,
      seed=0,
      schedule="constant",
      spec=classifier_encoding.InputSpec(encoding="paper", stats=False),
  )
  return cfg, classifier_train.fit(cfg, train)


def _cnn_params(g):
  p = g // 4
  return (9 * 16 + 16) + (9 * 16 * 32 + 32) + (p * p * 32 * 128 + 128) + (128 * 64 + 64) + 65


@pytest.mark.parametrize(
    "name,expected",
    [
        ("cnn", _cnn_params(G)),
        ("one_conv", (9 * 16 + 16) + ((G // 2) ** 2 * 16 * 128 + 128) + (128 * 64 + 64) + 65),
        ("mlp", (G * G * 128 + 128) + (128 * 64 + 64) + 65),
        ("linear", G * G + 1),
        ("cnn_counts", _cnn_params(G) + 9 * 16),  # its first conv reads two channels
        ("rescnn", None),
        ("rescnn_m", None),
        ("rescnn_xl", None),
        ("cellformer", None),
    ],
)
def test_output_shape_and_parameter_count(name, expected):
  model = models.make_model(name)
  x = jnp.zeros((5, G, G, 2))
  aux = jnp.zeros((5, 1))
  params = model.init(jax.random.key(0), x, aux)["params"]
  out = model.apply({"params": params}, x, aux)
  assert out.shape == (5,)
  if expected is not None:
    assert models.param_count(params) == expected
  else:
    # residual CNN reads the count channel and the distance: changing them changes the output
    x2 = x.at[..., 1].set(1.0)
    assert not np.allclose(model.apply({"params": params}, x2, aux + 1.0), out)


@pytest.mark.slow
def test_model_sizes_grow_and_cellformer_needs_whole_tokens():
  x, aux = jnp.zeros((2, G, G, 3)), jnp.zeros((2, 1))
  count = lambda n: models.param_count(
      models.make_model(n).init(jax.random.key(0), x, aux)["params"]
  )
  sizes = [count(n) for n in ("rescnn", "rescnn_m", "rescnn_l", "rescnn_xl")]
  assert sizes == sorted(sizes) and sizes[0] < 20_000 and sizes[-1] > 2_000_000, sizes
  assert count("cellformer_l") > 5 * count("cellformer")
  # a token is 4 x 4 cells: each token's cells, and only those, move its own embedding
  m = models.make_model("cellformer")
  params = m.init(jax.random.key(0), x, aux)["params"]
  poke = lambda r, c: m.apply({"params": params}, x.at[0, r, c, 0].set(1.0), aux)[0]
  base = m.apply({"params": params}, x, aux)[0]
  assert not np.isclose(poke(0, 0), base) and not np.isclose(poke(15, 15), base)
  with pytest.raises(ValueError, match="patch=5 must divide the edge grid 16"):
    models.make_model("cellformer", patch=5).init(jax.random.key(0), x, aux)


def test_paper_models_ignore_count_channel():
  model = models.make_model("cnn")
  x = jax.random.normal(jax.random.key(0), (3, G, G, 2))
  params = model.init(jax.random.key(1), x, jnp.zeros((3, 1)))["params"]
  a = model.apply({"params": params}, x, jnp.zeros((3, 1)))
  b = model.apply({"params": params}, x.at[..., 1].set(5.0), jnp.ones((3, 1)))
  np.testing.assert_allclose(a, b)
  # cnn_counts reads the count channel (but not the distance)
  model = models.make_model("cnn_counts")
  params = model.init(jax.random.key(1), x, jnp.zeros((3, 1)))["params"]
  a = model.apply({"params": params}, x, jnp.zeros((3, 1)))
  assert not np.allclose(
      a, model.apply({"params": params}, x.at[..., 1].set(5.0), jnp.zeros((3, 1)))
  )
  np.testing.assert_allclose(a, model.apply({"params": params}, x, jnp.ones((3, 1))))


@pytest.mark.slow
def test_cnn_learns_rule_and_beats_variance_baseline(data, trained_cnn):
  _, test = data
  cfg, res = trained_cnn
  x, aux = classifier_encoding.make_inputs(test, cfg.spec)
  logits = classifier_train.predict_outputs(classifier_train.build_model(cfg), res.params, x, aux)
  auc = metrics.evaluate(test.label, logits)["auc"]
  var_auc = metrics.evaluate(test.label, models.variance_score(test.heights, test.counts))["auc"]
  assert auc >= 0.95, auc
  assert auc > var_auc + 0.05, (auc, var_auc)
  losses = [h["train_loss"] for h in res.history]
  assert losses[-1] < 0.7 * losses[0]
  assert res.examples_per_s > 0
  # other weights of the same architecture: the same compiled program, their own outputs
  model = classifier_train.build_model(cfg)
  before = classifier_train._apply._cache_size()
  other = jax.tree.map(lambda p: p * 0.5, res.params)
  half = classifier_train.predict_outputs(model, other, x, aux)
  assert classifier_train._apply._cache_size() == before
  ref = model.apply({"params": other}, x[:8], aux[:8])
  np.testing.assert_allclose(np.asarray(half[:8]), np.asarray(ref), rtol=1e-5, atol=1e-5)
  assert not np.allclose(np.asarray(half), np.asarray(logits))


def test_checkpoint_round_trip_identical_predictions(tmp_path, data, trained_cnn):
  _, test = data
  cfg, res = trained_cnn
  path = classifier_checkpoints.save_classifier(tmp_path / "clf", res.params, cfg, G)
  predict, cfg2, _ = classifier_checkpoints.load_classifier(path)
  assert cfg2 == cfg
  x, aux = classifier_encoding.make_inputs(test, cfg.spec)
  ref = jax.nn.sigmoid(
      classifier_train.predict_outputs(classifier_train.build_model(cfg), res.params, x, aux)
  )
  # the same function (inputs encoded inside the jitted predict: equal up to float rounding)
  np.testing.assert_allclose(np.asarray(predict(test)), np.asarray(ref), rtol=1e-5, atol=1e-6)


def test_corrupted_or_missing_checkpoint_names_the_file(tmp_path, trained_cnn):
  cfg, res = trained_cnn
  with pytest.raises(FileNotFoundError, match="classifier.json"):
    classifier_checkpoints.load_classifier(tmp_path / "nothing")
  path = classifier_checkpoints.save_classifier(tmp_path / "clf", res.params, cfg, G)
  (path / "classifier.json").write_text("{not json")
  with pytest.raises(ValueError, match="classifier.json is corrupt"):
    classifier_checkpoints.load_classifier(path)


@pytest.mark.slow
def test_deterministic_for_a_seed_and_regression_loss(data):
  train, _ = data
  small = jax.tree.map(lambda a: a[:600], train)
  cfg = classifier_train.TrainConfig(model="linear", epochs=3, batch_size=64, seed=3)
  a, b = classifier_train.fit(cfg, small), classifier_train.fit(cfg, small)
  for x, y in zip(jax.tree.leaves(a.params), jax.tree.leaves(b.params)):
    np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
  c = classifier_train.fit(
      classifier_train.TrainConfig(model="linear", epochs=3, batch_size=64, seed=4), small
  )
  assert not np.allclose(
      np.asarray(c.params["Dense_0"]["kernel"]), np.asarray(a.params["Dense_0"]["kernel"])
  )
  reg = classifier_train.fit(
      classifier_train.TrainConfig(
          model="mlp", loss="mse", epochs=4, batch_size=64, pos_weight="none"
      ),
      small,
  )
  assert reg.history[-1]["train_loss"] < reg.history[0]["train_loss"]


def test_bad_train_config_rejected():
  with pytest.raises(ValueError, match="unknown model 'vgg'"):
    classifier_train.TrainConfig(model="vgg").validate()
  with pytest.raises(ValueError, match="loss"):
    classifier_train.TrainConfig(loss="hinge").validate()
  with pytest.raises(ValueError, match="val_fraction"):
    classifier_train.TrainConfig(val_fraction=1.5).validate()


@pytest.mark.slow
def test_study_trains_and_evaluates_from_config(tmp_path, monkeypatch):
  from experiments.configs.classifier import get_config
  from superedge_jax.classifier.study import evaluate_classifiers, train_classifiers

  cfg = get_config()
  cfg.models = "linear,mlp"
  cfg.data.n_train, cfg.data.n_test = 600, 300
  cfg.train.epochs, cfg.train.batch_size, cfg.train.seeds = 2, 64, 2
  train_classifiers(cfg, tmp_path, log=lambda s: None)
  summary = evaluate_classifiers(cfg, tmp_path, log=lambda s: None)
  assert set(summary["models"]) == {"linear", "mlp", "variance", "lookahead", "tree", "tree_full"}
  assert (
      summary["learned"] == ["linear", "mlp"] and summary["test_rollouts"] == 300
  )  # synthetic: one per edge
  for name, m in summary[
      "models"
  ].items():  # every score with its interval, learned and trees over 2 seeds
    assert (
        m["auc_ci"][0] <= m["auc"] <= m["auc_ci"][1] and m["ap_ci"][0] <= m["ap"] <= m["ap_ci"][1]
    ), name
    assert m["auc_seeds"]["seeds"] == (1 if name in ("variance", "lookahead") else 2), name
  assert (tmp_path / "checkpoints" / "mlp").is_dir() and (
      tmp_path / "checkpoints" / "mlp_seed1"
  ).is_dir()
  first = classifier_checkpoints.load_classifier(tmp_path / "checkpoints" / "mlp")[1]
  assert (
      first.seed,
      classifier_checkpoints.load_classifier(tmp_path / "checkpoints" / "mlp_seed1")[1].seed,
  ) == (0, 1)
  for f in (
      "metrics.json",
      "train_metrics.json",
      "figures/roc_pr.png",
      "figures/variance_hist.png",
      "figures/gallery.png",
      "figures/auc_vs_lookahead.png",
      "figures/auc_vs_distance.png",
      "figures/training_curves.png",
      "training_curves.csv",
  ):
    assert (tmp_path / f).exists(), f
  import csv

  curves = list(csv.DictReader(open(tmp_path / "training_curves.csv")))
  trained = json.loads((tmp_path / "train_metrics.json").read_text())
  assert len(curves) == sum(len(r["history"]) for v in trained.values() for r in v["seeds"])
  best = [(c["model"], int(c["seed"]), int(c["epoch"])) for c in curves if c["best"] == "1"]
  assert best == [(m, r["seed"], r["best_epoch"]) for m, v in trained.items() for r in v["seeds"]]
  details = json.loads((tmp_path / "metrics.json").read_text())["details"]
  assert set(details["mlp"]["by_lookahead"]) == {"0", "1", "2", "3", "4"}
  # a re-run on the same data and config keeps the trained models (an interrupted study resumes)
  logs, fits = [], []
  real_fit = classifier_train.fit

  def counting_fit(c, *a, **k):
    fits.append(c.model)
    return real_fit(c, *a, **k)

  monkeypatch.setattr(classifier_train, "fit", counting_fit)
  before = json.loads((tmp_path / "train_metrics.json").read_text())
  again = train_classifiers(cfg, tmp_path, log=logs.append)
  assert fits == [] and sum(m.startswith("kept") for m in logs) == 4
  assert again == before
  cfg.train.epochs = 3  # another config: trained again
  train_classifiers(cfg, tmp_path, log=logs.append)
  assert fits == ["linear"] * 2 + ["mlp"] * 2
  cfg.data.n_train = 500  # other data, same config: trained again
  train_classifiers(cfg, tmp_path, log=logs.append)
  assert fits == (["linear"] * 2 + ["mlp"] * 2) * 2
  cfg.models = "linear,vgg"
  with pytest.raises(ValueError, match="config.models: unknown model 'vgg'"):
    train_classifiers(cfg, tmp_path)
  cfg.models = "linear"
  cfg.train.label = "fall"  # falls only: needs a collected dataset's outcomes
  with pytest.raises(
      ValueError,
      match="train.label='fall' / target='cost' / heights='observed' need data.source='dataset'",
  ):
    train_classifiers(cfg, tmp_path)
  cfg.train.label, cfg.train.loss, cfg.train.target = (
      "failure",
      "mse",
      "energy",
  )  # efforts: a dataset's too
  with pytest.raises(
      ValueError,
      match="train.label='failure' / target='energy' / heights='observed' need data.source='dataset'",
  ):
    train_classifiers(cfg, tmp_path)


@pytest.mark.slow
def test_energy_regression_study_on_a_dataset_and_its_cost_reading(data, tmp_path):
  from experiments.configs.classifier import get_config
  from superedge_jax.navigation.study import cost_reading
  from superedge_jax.data import dataset
  from superedge_jax.classifier.study import evaluate_classifiers, train_classifiers

  train, test = (jax.tree.map(lambda a: np.asarray(a[:n]), b) for b, n in zip(data, (600, 300)))
  rng = np.random.default_rng(0)
  # an effort target that grows with the field's relief, so that it can be learnt
  effort = lambda b: (
      200.0
      + 800.0 * np.ptp(b.heights.reshape(len(b.label), -1), axis=1)
      + rng.normal(0, 5.0, len(b.label))
  ).astype(np.float32)
  e_tr, e_te = effort(train), effort(test)
  dataset.save_chunk(tmp_path / "train", 0, train, energy=e_tr)
  dataset.save_chunk(tmp_path / "test", 0, test, energy=e_te)
  cfg = get_config()
  cfg.models = "mlp"
  cfg.data.update(
      source="dataset", train_path=str(tmp_path / "train"), test_path=str(tmp_path / "test")
  )
  cfg.train.update(
      epochs=3,
      batch_size=64,
      loss="mse",
      target="energy",
      pos_weight="none",
      seeds=1,
      baselines="variance",
  )
  cfg.spec.cost_scale = 300.0
  with pytest.raises(ValueError, match="val_split='rollout' needs the rollout of every example"):
    train_classifiers(
        cfg, tmp_path / "study", log=lambda s: None
    )  # a hand-made dataset has no rollouts
  cfg.train.val_split = "example"
  train_classifiers(cfg, tmp_path / "study", log=lambda s: None)
  evaluate_classifiers(cfg, tmp_path / "study", log=lambda s: None)
  reg = json.loads((tmp_path / "study" / "metrics.json").read_text())["details"]["mlp"][
      "regression"
  ]
  assert reg["n"] == 300 and abs(reg["target_mean"] - float(e_te.mean())) < 1e-3 and reg["mae"] > 0
  ckpt = tmp_path / "study" / "checkpoints" / "mlp"
  extra = json.loads((ckpt / classifier_checkpoints.CONFIG_FILE).read_text())["extra"]
  assert extra["target"] == "energy"
  np.testing.assert_allclose(
      [extra["target_quantiles"][k] for k in ("q10", "q50", "q90")],
      np.quantile(e_tr.astype(np.float64), [0.1, 0.5, 0.9]),
      rtol=1e-6,
  )
  off, scale = cost_reading(ckpt, "mse", None, None)
  assert off == extra["target_quantiles"]["q50"] and scale == extra["target_quantiles"]["q90"] - off
  assert cost_reading(ckpt, "mse", 10.0, 5.0) == (10.0, 5.0)
  with pytest.raises(ValueError, match="regression checkpoints"):
    cost_reading(ckpt, "bce", 1.0, None)
  # a regression target needs the regression loss, and a dataset that holds it
  cfg.train.loss = "bce"
  with pytest.raises(ValueError, match="train.target='energy'"):
    train_classifiers(cfg, tmp_path / "bad", log=lambda s: None)
  cfg.train.update(loss="mse", target="tracking")
  with pytest.raises(ValueError, match="'tracking' field"):
    train_classifiers(cfg, tmp_path / "bad", log=lambda s: None)
  cfg.train.target = "torque"
  with pytest.raises(ValueError, match="train.target must be one of"):
    train_classifiers(cfg, tmp_path / "bad", log=lambda s: None)


def test_regression_metrics_match_sklearn_and_scipy():
  from scipy.stats import spearmanr
  from sklearn.metrics import mean_absolute_error, mean_squared_error, r2_score
  from superedge_jax.classifier.evaluation import regression_metrics

  rng = np.random.default_rng(2)
  y = np.round(rng.gamma(2.0, 100.0, 500), 0)  # ties in the target
  p = y + rng.normal(0, 40.0, 500)
  m = regression_metrics(y, p)
  np.testing.assert_allclose(m["mae"], mean_absolute_error(y, p), rtol=1e-12)
  np.testing.assert_allclose(m["rmse"], np.sqrt(mean_squared_error(y, p)), rtol=1e-12)
  np.testing.assert_allclose(m["r2"], r2_score(y, p), rtol=1e-12)
  np.testing.assert_allclose(m["spearman"], spearmanr(y, p).statistic, rtol=1e-10)
  const = regression_metrics(np.ones(4), np.arange(4.0))
  assert const["r2"] is None and const["spearman"] is None
  with pytest.raises(ValueError, match="must be equal"):
    regression_metrics(np.ones(3), np.ones(4))
