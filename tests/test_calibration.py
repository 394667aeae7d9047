"""Calibration: expected calibration error against a NumPy reference, a calibrated score
scores near 0 and a miscalibrated one does not, Platt scaling recovers a known distortion."""

import jax
import numpy as np
import pytest

from superedge_jax.classifier import calibration


def _numpy_ece(y, p, n_bins):
  idx = np.minimum((p * n_bins).astype(int), n_bins - 1)
  total = 0.0
  for b in range(n_bins):
    m = idx == b
    if m.any():
      total += m.sum() / len(p) * abs(y[m].mean() - p[m].mean())
  return total


def _calibrated(seed, n=20000):
  rng = np.random.default_rng(seed)
  p = rng.beta(0.6, 1.8, size=n).astype(np.float32)
  y = (rng.uniform(size=n) < p).astype(np.float32)  # each label drawn with its own probability
  return y, p


@pytest.mark.parametrize("n_bins", [1, 10, 15])
def test_ece_matches_numpy_jitted_and_eager(n_bins):
  y, p = _calibrated(0, 3000)
  p = np.concatenate([p, [0.0, 1.0]]).astype(np.float32)  # both ends of [0, 1]
  y = np.concatenate([y, [0.0, 1.0]]).astype(np.float32)
  ref = _numpy_ece(y, p, n_bins)
  assert float(calibration.expected_calibration_error(y, p, n_bins)) == pytest.approx(ref, abs=1e-6)
  jitted = jax.jit(calibration.expected_calibration_error, static_argnums=2)
  assert float(jitted(y, p, n_bins)) == pytest.approx(ref, abs=1e-6)
  r = calibration.reliability(y, p, n_bins)
  assert int(np.asarray(r.count).sum()) == len(p)


def test_calibrated_score_near_zero_miscalibrated_not():
  y, p = _calibrated(1)
  assert float(calibration.expected_calibration_error(y, p)) < 0.015
  over = np.clip(p * 1.8, 0, 1)  # overconfident in failures, as balanced class weights make it
  assert float(calibration.expected_calibration_error(y, over)) > 0.1
  assert float(calibration.expected_calibration_error(y, np.full_like(p, 0.5))) > 0.2


def test_platt_scaling_undoes_a_logit_distortion_and_is_chosen_only_if_it_helps():
  y, p = _calibrated(2)
  logit = np.log(p / (1 - p + 1e-7) + 1e-7)
  distorted = 2.5 * logit + 1.2  # what a sharper, shifted model would output
  fit = calibration.fit_platt(distorted, y)
  assert float(fit.scale) == pytest.approx(1 / 2.5, rel=0.05)
  assert float(fit.bias) == pytest.approx(-1.2 / 2.5, abs=0.05)
  assert float(calibration.expected_calibration_error(y, calibration.apply(distorted, fit))) < 0.015
  chosen = calibration.choose(distorted, y)
  assert chosen["used"] and chosen["val_ece_calibrated"] < chosen["val_ece_raw"]
  # already calibrated logits: the identity is kept unless the fit is better on this data
  kept = calibration.choose(logit, y)
  assert kept["val_ece_calibrated"] < kept["val_ece_raw"] or (kept["scale"], kept["bias"]) == (
      1.0,
      0.0,
  )


@pytest.mark.slow
def test_a_trained_classifier_stores_and_applies_its_calibration(tmp_path):
  from superedge_jax.classifier import checkpoints as classifier_checkpoints
  from superedge_jax.classifier import train
  from superedge_jax.data import synthetic

  data = synthetic.make_synthetic(jax.random.key(0), 1200, grid=8)
  cfg = train.TrainConfig(model="linear", epochs=3, batch_size=64, pos_weight="balanced")
  res = train.fit(cfg, data)
  c = res.calibration
  assert set(c) >= {"scale", "bias", "val_ece_raw", "val_ece_calibrated", "used"}
  classifier_checkpoints.save_classifier(tmp_path / "m", res.params, cfg, 8, {"calibration": c})
  cal, _, _ = classifier_checkpoints.load_classifier(tmp_path / "m")
  raw, _, _ = classifier_checkpoints.load_classifier(tmp_path / "m", calibrated=False)
  p_cal, p_raw = np.asarray(cal(data)), np.asarray(raw(data))
  logit = np.log(p_raw) - np.log1p(-p_raw)
  np.testing.assert_allclose(p_cal, 1 / (1 + np.exp(-(c["scale"] * logit + c["bias"]))), atol=2e-5)
