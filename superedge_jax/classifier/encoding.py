"""How an ``EdgeBatch`` becomes a network's input: the input spec saved with every checkpoint,
the masked and the paper's encodings, the mask-aware patch statistics the tree baseline reads,
and the training augmentations (mirror, dihedral)."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from superedge_jax.classifier import baselines

# "masked": heights relative to the observed cells' median (a ground reference of the patch),
# unseen cells at that median (0), an observed-cell mask channel, and scalar inputs (distance,
# observed share, the median's height relative to the base); "paper": the paper's input,
# heights relative to the robot's base with unseen cells at the dataset's fill value and no
# mask (unseen cells look like ground at the base's height)
ENCODINGS = ("masked", "paper")
# "mirror": a random half of every minibatch mirrored across the edge axis (the region's
# rows; the symmetry of edge-aligned patches, ``edges.frame='edge'``); "dihedral": one of the
# square's 8 symmetries each (for world-aligned patches, whose heading the input lacks)
AUGMENTS = ("none", "mirror", "dihedral")


@dataclasses.dataclass(frozen=True)
class InputSpec:
  """How an EdgeBatch becomes network input; saved with the checkpoint (same at test time)."""

  # "masked" (unseen cells marked, heights against the observed median) or "paper"
  encoding: str = "masked"
  height_scale: float = 0.3  # heights are divided by this (m)
  use_counts: bool = True  # one more channel: log(1 + count) / log(1 + count_scale)
  count_scale: float = 8.0  # counts are read as log(1 + count) / log(1 + count_scale)
  distance_scale: float = 5.0  # aux input: distance / distance_scale
  cost_scale: float = 10000.0  # regression targets: cost / cost_scale
  # "masked" only: 12 more scalar inputs, the mask-aware patch statistics the tree baseline
  # reads (:func:`patch_stats`: observed shares, point count, variance, range, largest step,
  # over the patch and its central strip, extremes against the median); off for "paper"
  stats: bool = True

  def validate(self):
    if self.encoding not in ENCODINGS:
      raise ValueError(f"spec.encoding must be one of {ENCODINGS}, got {self.encoding!r}")
    if self.stats and self.encoding != "masked":
      raise ValueError(
          "spec.stats=True needs spec.encoding='masked' (the paper's input has none): "
          "set spec.stats=False with spec.encoding='paper'"
      )
    for name in ("height_scale", "count_scale", "distance_scale", "cost_scale"):
      if not float(getattr(self, name)) > 0:
        raise ValueError(f"spec.{name} must be > 0, got {getattr(self, name)!r}")
    return self


def input_dims(spec: InputSpec):
  """(channels, scalar inputs) of :func:`make_inputs` under ``spec``."""
  if spec.encoding == "paper":
    return 1 + int(spec.use_counts), 1
  return 2 + int(spec.use_counts), 3 + len(STATS) * int(spec.stats)


def masked_reference(heights, counts):
  """(N,) the median of each example's observed cells (``counts`` > 0) and (N,) their share
  of the cells; 0 and 0 where none is observed."""
  h = jnp.asarray(heights, jnp.float32)
  seen = jnp.asarray(counts) > 0
  flat = lambda a: a.reshape(a.shape[:-2] + (-1,))  # noqa: E731
  med = jnp.nanmedian(jnp.where(flat(seen), flat(h), jnp.nan), axis=-1)
  share = jnp.mean(flat(seen), axis=-1, dtype=jnp.float32)
  return jnp.where(share > 0, med, 0.0), share


# the statistics of :func:`patch_stats`, in order: the tree baseline's features but the
# distance, which every masked input has already
STATS = tuple(f for f in baselines.FEATURES if f != "distance")


def _masked_stats(h, m):
  """(variance, range, median, max above median, max below median) over the last axis where
  ``m``; 0 where fewer than 2 cells are observed (the median: where none is)."""
  n = jnp.sum(m, axis=-1)
  cnt = jnp.maximum(n, 1)
  mean = jnp.sum(jnp.where(m, h, 0.0), axis=-1) / cnt
  var = jnp.sum(jnp.where(m, (h - mean[:, None]) ** 2, 0.0), axis=-1) / cnt
  hi = jnp.max(jnp.where(m, h, -jnp.inf), axis=-1)
  lo = jnp.min(jnp.where(m, h, jnp.inf), axis=-1)
  med = jnp.where(n >= 1, jnp.nanmedian(jnp.where(m, h, jnp.nan), axis=-1), 0.0)
  z = lambda a: jnp.where(n >= 2, a, 0.0)  # noqa: E731
  return z(var), z(hi - lo), med, z(hi - med), z(med - lo)


def _max_step(h, m):
  """(N,) the largest height difference between 4-neighbour cells both observed."""
  rows = jnp.where(m[:, 1:] & m[:, :-1], jnp.abs(h[:, 1:] - h[:, :-1]), 0.0)
  cols = jnp.where(m[:, :, 1:] & m[:, :, :-1], jnp.abs(h[:, :, 1:] - h[:, :, :-1]), 0.0)
  return jnp.maximum(jnp.max(rows, axis=(1, 2)), jnp.max(cols, axis=(1, 2)))


def patch_stats(heights, counts):
  """(N, len(STATS)) statistics of each patch's observed cells (``counts`` > 0), in JAX: the
  tree baseline's ``baselines.patch_features`` (but the distance), for the learned models
  and inside the planner."""
  h = jnp.asarray(heights, jnp.float32)
  c = jnp.asarray(counts, jnp.float32)
  m = c > 0
  n, g = h.shape[0], h.shape[-1]
  var, rng, med, above, below = _masked_stats(h.reshape(n, -1), m.reshape(n, -1))
  lo, hi = g // 4, g - g // 4
  strip = _masked_stats(h[:, lo:hi].reshape(n, -1), m[:, lo:hi].reshape(n, -1))
  cols = [
      jnp.mean(m.reshape(n, -1), axis=1, dtype=jnp.float32),
      jnp.log1p(jnp.sum(c.reshape(n, -1), axis=1)),
      var,
      rng,
      _max_step(h, m),
      strip[0],
      strip[1],
      _max_step(h[:, lo:hi], m[:, lo:hi]),
      above,
      below,
      med,
      jnp.mean(m[:, :, g // 2 :].reshape(n, -1), axis=1, dtype=jnp.float32),
  ]
  return jnp.stack(cols, axis=1)


def scaled_stats(stats, spec: InputSpec):
  """:func:`patch_stats` at the network's scale: heights / height_scale, variances / its
  square, the log point count / 10; shares as they are."""
  hs = spec.height_scale
  scale = jnp.array([1.0, 1.0 / 10.0, 1 / hs**2, 1 / hs, 1 / hs, 1 / hs**2, 1 / hs, 1 / hs])
  scale = jnp.concatenate([scale, jnp.full((3,), 1 / hs), jnp.ones((1,))])
  return stats * scale


def make_inputs(batch, spec: InputSpec):
  """(x (N, G, G, C), aux (N, A)) of an EdgeBatch under ``spec.encoding`` (see ENCODINGS):
  "masked" gives channels (heights - median) / height_scale with unseen cells 0, the
  observed mask, [log-counts] and scalars (distance, observed share, median / height_scale);
  "paper" gives heights / height_scale, [log-counts] and the distance."""
  # jnp, not NumPy: a dataset loaded from disk holds NumPy (and float16) arrays, which the
  # jitted training steps could not index with traced batch indices
  h = jnp.asarray(batch.heights, jnp.float32)
  c = jnp.asarray(batch.counts, jnp.float32)
  d = jnp.asarray(batch.distance, jnp.float32) / spec.distance_scale
  logc = [jnp.log1p(c) / jnp.log1p(spec.count_scale)] if spec.use_counts else []
  if spec.encoding == "paper":
    x = jnp.stack([h / spec.height_scale] + logc, axis=-1)
    return x, d[:, None]
  seen = c > 0
  ref, share = masked_reference(h, c)
  rel = jnp.where(seen, h - ref[:, None, None], 0.0) / spec.height_scale
  x = jnp.stack([rel, seen.astype(jnp.float32)] + logc, axis=-1)
  aux = jnp.stack([d, share, ref / spec.height_scale], axis=-1)
  if spec.stats:
    aux = jnp.concatenate([aux, scaled_stats(patch_stats(h, c), spec)], axis=-1)
  return x, aux


def mirror(x):
  """Mirrors network inputs (N, G, G, C) across the edge axis: the region's rows (y -> -y)."""
  return x[:, ::-1]


def augment_inputs(key, x, kind: str):
  """A random symmetry of each example (see AUGMENTS); "none" returns ``x``."""
  if kind == "none":
    return x
  n = x.shape[0]
  if kind == "mirror":
    flip = jax.random.bernoulli(key, 0.5, (n,))
    return jnp.where(flip[:, None, None, None], mirror(x), x)
  variants = jnp.stack([jnp.rot90(v, k, axes=(1, 2)) for v in (x, mirror(x)) for k in range(4)])
  pick = jax.random.randint(key, (n,), 0, 8)
  return variants[pick, jnp.arange(n)]
