"""Calibration of a classifier's probabilities: expected calibration error, reliability
curves, and a two-parameter (Platt) rescaling of the logits fitted on validation data.

The navigation reads the classifier's output as a probability (cost length x (1 + w p),
edges above a threshold blocked), so p should mean what it says. Training with balanced
class weights shifts the logits by about log(negatives / positives), which temperature
scaling alone cannot undo; Platt scaling, p = sigmoid(a * logit + b), is temperature scaling
(a = 1 / T) with a bias, and is kept only where it lowers the validation error.

Everything here is jittable with static shapes (``n_bins`` is static).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

N_BINS = 15


class Reliability(NamedTuple):
  """A reliability curve over equal-width probability bins."""

  confidence: jax.Array  # (B,) mean predicted probability in each bin (0 where empty)
  frequency: jax.Array  # (B,) share of positives in each bin (0 where empty)
  count: jax.Array  # (B,) examples in each bin


def reliability(labels, probs, n_bins: int = N_BINS) -> Reliability:
  """Equal-width bins over [0, 1] (a probability of exactly 1 goes to the last bin)."""
  p = jnp.asarray(probs, jnp.float32)
  y = jnp.asarray(labels, jnp.float32)
  idx = jnp.clip(jnp.floor(p * n_bins), 0, n_bins - 1).astype(jnp.int32)
  cnt = jax.ops.segment_sum(jnp.ones_like(p), idx, num_segments=n_bins)
  conf = jax.ops.segment_sum(p, idx, num_segments=n_bins) / jnp.maximum(cnt, 1.0)
  freq = jax.ops.segment_sum(y, idx, num_segments=n_bins) / jnp.maximum(cnt, 1.0)
  return Reliability(conf, freq, cnt)


def expected_calibration_error(labels, probs, n_bins: int = N_BINS) -> jax.Array:
  """sum over bins of (bin share) x |share of positives - mean probability|."""
  r = reliability(labels, probs, n_bins)
  return jnp.sum(r.count * jnp.abs(r.frequency - r.confidence)) / jnp.maximum(jnp.sum(r.count), 1.0)


class Platt(NamedTuple):
  """p = sigmoid(scale * logit + bias); (1, 0) is the identity."""

  scale: jax.Array
  bias: jax.Array


IDENTITY = Platt(np.float32(1.0), np.float32(0.0))  # NumPy: importing initialises no JAX backend


def apply(logits, c: Platt) -> jax.Array:
  """Calibrated probabilities of ``logits``."""
  return jax.nn.sigmoid(c.scale * jnp.asarray(logits, jnp.float32) + c.bias)


def fit_platt(
    logits, labels, iters: int = 100, ridge: float = 1e-6, max_step: float = 0.5
) -> Platt:
  """The scale and bias minimising the mean log loss of ``sigmoid(scale * logit + bias)``
  against ``labels``: Newton's method on the two parameters from the identity, each step at
  most ``max_step`` long (saturated logits make the Hessian small and a full step overshoot)."""
  z = jnp.asarray(logits, jnp.float32)
  y = jnp.asarray(labels, jnp.float32)
  feats = jnp.stack([z, jnp.ones_like(z)], axis=1)  # (N, 2)

  def step(w, _):
    p = jax.nn.sigmoid(feats @ w)
    grad = feats.T @ (p - y) / z.shape[0]
    hess = (feats * (p * (1 - p))[:, None]).T @ feats / z.shape[0] + ridge * jnp.eye(2)
    d = jnp.linalg.solve(hess, grad)
    return w - d * jnp.minimum(1.0, max_step / jnp.maximum(jnp.linalg.norm(d), 1e-12)), None

  w, _ = jax.lax.scan(step, jnp.array([1.0, 0.0], jnp.float32), None, length=iters)
  return Platt(w[0], w[1])


def choose(logits, labels, n_bins: int = N_BINS) -> dict:
  """Fits Platt scaling on validation ``logits`` / ``labels``; returns the parameters to use
  (the fit where it lowers the validation ECE, else the identity) with both errors."""
  fit = fit_platt(logits, labels)
  raw = float(
      expected_calibration_error(labels, jax.nn.sigmoid(jnp.asarray(logits, jnp.float32)), n_bins)
  )
  cal = float(expected_calibration_error(labels, apply(logits, fit), n_bins))
  use = cal < raw
  c = fit if use else IDENTITY
  return {
      "scale": float(c.scale),
      "bias": float(c.bias),
      "fitted_scale": float(fit.scale),
      "fitted_bias": float(fit.bias),
      "val_ece_raw": raw,
      "val_ece_calibrated": cal,
      "used": bool(use),
  }
