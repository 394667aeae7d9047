"""Edge classifiers (Flax linen) and the variance baseline.

Registry ``MODELS``: the paper's CNN and its three ablations, and one stronger model:

- ``cnn``: 2 conv layers separated by max pooling, flatten, 3 fully connected layers with
  ReLU (the paper's Figure 2);
- ``one_conv``: the last conv layer removed;
- ``mlp``: no conv layers (flattened heights into the 3 FC layers);
- ``linear``: one linear layer (a single-layer perceptron);
- ``cnn_counts`` (beyond the paper): the paper's CNN over every input channel (the heights
  and, with ``spec.use_counts``, the point-count channel), so that the count channel's worth
  is measured on the paper's architecture (``cnn`` against ``cnn_counts``);
- ``rescnn`` (beyond the paper): a small residual CNN over the height and point-count
  channels, with the look-ahead distance fed to its head.

All map ``(x (N, G, G, C), aux (N, A)) -> logits (N,)``; the paper's models read channel 0
only and ignore ``aux``; ``cnn_counts`` ignores ``aux`` too. The variance baseline is not trained: its score is the variance
of the observed cells' heights (``variance_score``), thresholded for hard decisions.
"""
from __future__ import annotations

from typing import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp


class PaperCNN(nn.Module):
  """The paper's CNN: two convolutions and two hidden dense layers over the edge height field."""
  conv_features: Sequence[int] = (16, 32)
  hidden: Sequence[int] = (128, 64)
  all_channels: bool = False  # the paper's: heights (channel 0) only

  @nn.compact
  def __call__(self, x, aux=None):
    h = x if self.all_channels else x[..., :1]
    for f in self.conv_features:
      h = nn.relu(nn.Conv(f, (3, 3), padding="SAME")(h))
      h = nn.max_pool(h, (2, 2), strides=(2, 2))
    h = h.reshape((h.shape[0], -1))
    for w in self.hidden:
      h = nn.relu(nn.Dense(w)(h))
    return nn.Dense(1)(h)[:, 0]


class MLP(nn.Module):
  """A multilayer perceptron over the flattened edge height field (an ablation of the paper's CNN)."""
  hidden: Sequence[int] = (128, 64)

  @nn.compact
  def __call__(self, x, aux=None):
    h = x[..., 0].reshape((x.shape[0], -1))
    for w in self.hidden:
      h = nn.relu(nn.Dense(w)(h))
    return nn.Dense(1)(h)[:, 0]


class Linear(nn.Module):
  """A logistic regression over the flattened edge height field (an ablation of the paper's CNN)."""
  @nn.compact
  def __call__(self, x, aux=None):
    return nn.Dense(1)(x[..., 0].reshape((x.shape[0], -1)))[:, 0]


class ResBlock(nn.Module):
  """Two 3 x 3 convolutions with a residual connection."""
  features: int

  @nn.compact
  def __call__(self, x):
    h = nn.relu(nn.Conv(self.features, (3, 3), padding="SAME")(x))
    h = nn.Conv(self.features, (3, 3), padding="SAME")(h)
    return nn.relu(x + h)


class ResCNN(nn.Module):
  """A residual CNN over heights and point counts that also reads the edge's distance."""
  features: int = 16
  blocks: int = 3
  hidden: int = 64

  @nn.compact
  def __call__(self, x, aux=None):
    h = nn.relu(nn.Conv(self.features, (3, 3), padding="SAME")(x))
    for i in range(self.blocks):
      h = ResBlock(self.features)(h)
      if i < self.blocks - 1:
        h = nn.max_pool(h, (2, 2), strides=(2, 2))
    h = jnp.concatenate([jnp.mean(h, axis=(1, 2)), jnp.max(h, axis=(1, 2))], axis=-1)
    if aux is not None:
      h = jnp.concatenate([h, aux], axis=-1)
    h = nn.relu(nn.Dense(self.hidden)(h))
    return nn.Dense(1)(h)[:, 0]


MODELS = {
    "cnn": lambda **kw: PaperCNN(**kw),
    "one_conv": lambda **kw: PaperCNN(conv_features=(16,), **kw),
    "mlp": lambda **kw: MLP(**kw),
    "linear": lambda **kw: Linear(**kw),
    "cnn_counts": lambda **kw: PaperCNN(all_channels=True, **kw),
    "rescnn": lambda **kw: ResCNN(**kw),
}
PAPER_MODELS = ("cnn", "one_conv", "mlp", "linear")
BASELINES = ("variance",)


def make_model(name: str, **kwargs) -> nn.Module:
  if name not in MODELS:
    raise ValueError(f"unknown model {name!r}; known: {sorted(MODELS)} (baselines: {list(BASELINES)})")
  return MODELS[name](**kwargs)


def variance_score(heights, counts) -> jax.Array:
  """Variance of the observed cells' heights per example (0 where fewer than 2 observed)."""
  m = (counts > 0).astype(jnp.float32)
  n = jnp.sum(m, axis=(-2, -1))
  mean = jnp.sum(heights * m, axis=(-2, -1)) / jnp.maximum(n, 1)
  var = jnp.sum(((heights - mean[..., None, None]) ** 2) * m, axis=(-2, -1)) / jnp.maximum(n, 1)
  return jnp.where(n >= 2, var, 0.0)


def param_count(params) -> int:
  return int(sum(p.size for p in jax.tree_util.tree_leaves(params)))
