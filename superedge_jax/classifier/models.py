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
  channels, with the look-ahead distance fed to its head (17.5k parameters on 16 x 16 edges);
  ``rescnn_m`` / ``rescnn_l`` / ``rescnn_xl``: the same, wider and deeper (about 0.14M, 0.72M
  and 2.9M parameters), the capacity sweep of a GPU-sized dataset;
- ``cellformer`` (another kind): a transformer over the patch's cells, in 4 x 4-cell tokens
  with learned position embeddings and a class token, whose attention relates distant cells of
  the patch in one layer (a step's two sides, a gap's rim) where a CNN needs depth; ``_l`` wider.

All map ``(x (N, G, G, C), aux (N, A), train) -> logits (N,)`` (``train``: dropout on).
Under the paper's input encoding (``paper_input=True``, ``InputSpec.encoding="paper"``) the
paper's models read channel 0 only and ignore ``aux`` (``cnn_counts`` reads every channel);
under the masked encoding every model reads every channel (heights, the observed-cell mask,
counts) and the scalar inputs. The variance baseline is not trained: its score is the variance
of the observed cells' heights (``variance_score``), thresholded for hard decisions.
"""

from __future__ import annotations

from typing import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp


def _dropout(h, rate: float, train: bool):
  return nn.Dropout(rate, deterministic=not train)(h) if rate > 0 else h


def _head(h, aux, hidden, paper_input: bool, dropout: float, train: bool):
  """The dense layers: ``hidden`` ReLU layers (each followed by dropout) and one logit; the
  scalar inputs ``aux`` join the flattened features unless ``paper_input``."""
  if aux is not None and not paper_input:
    h = jnp.concatenate([h, aux], axis=-1)
  for w in hidden:
    h = _dropout(nn.relu(nn.Dense(w)(h)), dropout, train)
  return nn.Dense(1)(h)[:, 0]


class PaperCNN(nn.Module):
  """The paper's CNN: two convolutions and two hidden dense layers over the edge height field.
  ``paper_input``: the paper's input, the height channel alone (all channels with
  ``all_channels``) and no scalar inputs; otherwise every channel and the scalars."""

  conv_features: Sequence[int] = (16, 32)
  hidden: Sequence[int] = (128, 64)
  all_channels: bool = False
  paper_input: bool = True
  dropout: float = 0.0

  @nn.compact
  def __call__(self, x, aux=None, train: bool = False):
    h = x if (self.all_channels or not self.paper_input) else x[..., :1]
    for f in self.conv_features:
      h = nn.relu(nn.Conv(f, (3, 3), padding="SAME")(h))
      h = nn.max_pool(h, (2, 2), strides=(2, 2))
    h = h.reshape((h.shape[0], -1))
    return _head(h, aux, self.hidden, self.paper_input, self.dropout, train)


class MLP(nn.Module):
  """A multilayer perceptron over the flattened edge height field (an ablation of the paper's CNN)."""

  hidden: Sequence[int] = (128, 64)
  paper_input: bool = True
  dropout: float = 0.0

  @nn.compact
  def __call__(self, x, aux=None, train: bool = False):
    h = (x[..., 0] if self.paper_input else x).reshape((x.shape[0], -1))
    return _head(h, aux, self.hidden, self.paper_input, self.dropout, train)


class Linear(nn.Module):
  """A logistic regression over the flattened edge height field (an ablation of the paper's CNN)."""

  paper_input: bool = True
  dropout: float = 0.0  # no hidden layer: unused

  @nn.compact
  def __call__(self, x, aux=None, train: bool = False):
    h = (x[..., 0] if self.paper_input else x).reshape((x.shape[0], -1))
    return _head(h, aux, (), self.paper_input, 0.0, train)


class ResBlock(nn.Module):
  """Two 3 x 3 convolutions with a residual connection."""

  features: int

  @nn.compact
  def __call__(self, x):
    h = nn.relu(nn.Conv(self.features, (3, 3), padding="SAME")(x))
    h = nn.Conv(self.features, (3, 3), padding="SAME")(h)
    return nn.relu(x + h)


class ResCNN(nn.Module):
  """A residual CNN over every input channel that also reads the scalar inputs (both
  encodings: it is not one of the paper's models)."""

  features: int = 16
  blocks: int = 3
  hidden: int = 64
  paper_input: bool = True  # unused: it always reads every channel and the scalars
  dropout: float = 0.0

  @nn.compact
  def __call__(self, x, aux=None, train: bool = False):
    h = nn.relu(nn.Conv(self.features, (3, 3), padding="SAME")(x))
    for i in range(self.blocks):
      h = ResBlock(self.features)(h)
      if i < self.blocks - 1:
        h = nn.max_pool(h, (2, 2), strides=(2, 2))
    h = jnp.concatenate([jnp.mean(h, axis=(1, 2)), jnp.max(h, axis=(1, 2))], axis=-1)
    return _head(h, aux, (self.hidden,), False, self.dropout, train)


class TransformerBlock(nn.Module):
  """Pre-norm self-attention and a 4x MLP, each with a residual connection."""

  dim: int
  heads: int

  @nn.compact
  def __call__(self, h):
    a = nn.LayerNorm()(h)
    h = h + nn.MultiHeadDotProductAttention(num_heads=self.heads, qkv_features=self.dim)(a, a)
    m = nn.Dense(self.dim)(nn.gelu(nn.Dense(4 * self.dim)(nn.LayerNorm()(h))))
    return h + m


class CellFormer(nn.Module):
  """A transformer over the edge patch: ``patch`` x ``patch`` cells of every channel make one
  token, embedded with a learned position, a class token read by the head with the scalar
  inputs."""

  dim: int = 64
  depth: int = 4
  heads: int = 4
  patch: int = 4
  hidden: int = 64
  paper_input: bool = True  # unused: it always reads every channel and the scalars
  dropout: float = 0.0

  @nn.compact
  def __call__(self, x, aux=None, train: bool = False):
    n, g, _, c = x.shape
    p = int(self.patch)
    if g % p:
      raise ValueError(f"cellformer: patch={p} must divide the edge grid {g}")
    t = x.reshape(n, g // p, p, g // p, p, c).transpose(0, 1, 3, 2, 4, 5)
    t = nn.Dense(self.dim)(t.reshape(n, (g // p) ** 2, p * p * c))
    pos = self.param("position", nn.initializers.normal(0.02), (1, t.shape[1], self.dim))
    cls = self.param("class_token", nn.initializers.zeros, (1, 1, self.dim))
    h = jnp.concatenate([jnp.broadcast_to(cls, (n, 1, self.dim)), t + pos], axis=1)
    for _ in range(self.depth):
      h = TransformerBlock(self.dim, self.heads)(h)
    h = nn.LayerNorm()(h[:, 0])
    return _head(h, aux, (self.hidden,), False, self.dropout, train)


MODELS = {
    "cnn": lambda **kw: PaperCNN(**kw),
    "one_conv": lambda **kw: PaperCNN(conv_features=(16,), **kw),
    "mlp": lambda **kw: MLP(**kw),
    "linear": lambda **kw: Linear(**kw),
    "cnn_counts": lambda **kw: PaperCNN(all_channels=True, **kw),
    "rescnn": lambda **kw: ResCNN(**kw),
    "rescnn_m": lambda **kw: ResCNN(**{"features": 48, "blocks": 3, "hidden": 128, **kw}),
    "rescnn_l": lambda **kw: ResCNN(**{"features": 96, "blocks": 4, "hidden": 256, **kw}),
    "rescnn_xl": lambda **kw: ResCNN(**{"features": 192, "blocks": 4, "hidden": 512, **kw}),
    "cellformer": lambda **kw: CellFormer(**kw),
    "cellformer_l": lambda **kw: CellFormer(**{"dim": 128, "depth": 6, "heads": 8, **kw}),
}
PAPER_MODELS = ("cnn", "one_conv", "mlp", "linear")
BASELINES = ("variance",)


def make_model(name: str, **kwargs) -> nn.Module:
  if name not in MODELS:
    raise ValueError(
        f"unknown model {name!r}; known: {sorted(MODELS)} (baselines: {list(BASELINES)})"
    )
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
