"""Training edge classifiers with optax: jitted steps, scanned epochs, early stopping, and
orbax checkpoints with the model's config beside them.

``fit(cfg, data)`` trains one model on an ``EdgeBatch`` (it splits off a validation set),
``save_classifier`` / ``load_classifier`` round-trip the trained function:
``load_classifier(path)`` returns a jittable ``predict(batch) -> probability`` (or the
predicted cost for regression) that rebuilds the model from ``classifier.json``.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import time
from pathlib import Path
from typing import Any, Dict, NamedTuple, Optional

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax.training import train_state

from superedge_jax.classifier import baselines
from superedge_jax.classifier import calibration as classifier_calibration
from superedge_jax.core import sections
from superedge_jax.classifier import metrics
from superedge_jax.classifier import models
from superedge_jax.data.batch import EdgeBatch

LOSSES = ("bce", "mse")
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
SCHEDULES = ("constant", "cosine")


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


@dataclasses.dataclass(frozen=True)
class TrainConfig:
  """Classifier training: model, loss, class weighting, optimiser, schedule, regularisation,
  augmentation, epochs and early stopping."""

  model: str = "cnn"
  model_kwargs: tuple = ()
  loss: str = "bce"  # "bce": a fall classifier; "mse": a cost regression
  pos_weight: Any = "balanced"  # "none", "balanced" or a float
  learning_rate: float = 1e-3  # AdamW's peak learning rate
  weight_decay: float = 1e-4  # AdamW's weight decay
  schedule: str = "cosine"  # learning rate: constant, or cosine decay over the epochs
  dropout: float = 0.0  # after each hidden dense layer
  label_smoothing: float = 0.0  # bce targets y (1 - s) + s / 2
  augment: str = "none"  # see AUGMENTS
  batch_size: int = 128  # examples per minibatch
  epochs: int = 30  # at most this many epochs (early stopping on the validation loss)
  patience: int = 5  # epochs without a better validation loss before training stops
  # share of the training rollouts held out for validation (whole rollouts)
  val_fraction: float = 0.2
  seed: int = 0  # training seed: the validation split and the initialisation
  devices: int = 0  # data-parallel over this many local devices (0: all of them)
  spec: InputSpec = InputSpec()

  def validate(self):
    if self.model not in models.MODELS:
      raise ValueError(f"train.model: unknown model {self.model!r}; known: {sorted(models.MODELS)}")
    if self.loss not in LOSSES:
      raise ValueError(f"train.loss must be one of {LOSSES}, got {self.loss!r}")
    if not (
        self.pos_weight in ("none", "balanced")
        or (isinstance(self.pos_weight, (int, float)) and self.pos_weight > 0)
    ):
      raise ValueError(
          f"train.pos_weight must be 'none', 'balanced' or > 0, got {self.pos_weight!r}"
      )
    for name in ("batch_size", "epochs", "patience"):
      if int(getattr(self, name)) < 1:
        raise ValueError(f"train.{name} must be >= 1, got {getattr(self, name)}")
    if not 0 < self.val_fraction < 1:
      raise ValueError(f"train.val_fraction must be in (0, 1), got {self.val_fraction}")
    if not self.learning_rate > 0:
      raise ValueError(f"train.learning_rate must be > 0, got {self.learning_rate}")
    if int(self.devices) < 0:
      raise ValueError(f"train.devices must be >= 0 (0: all local devices), got {self.devices}")
    for name, allowed in (("schedule", SCHEDULES), ("augment", AUGMENTS)):
      if getattr(self, name) not in allowed:
        raise ValueError(f"train.{name} must be one of {allowed}, got {getattr(self, name)!r}")
    if not (0 <= self.dropout < 1 and 0 <= self.label_smoothing < 1):
      raise ValueError(
          f"train.dropout and train.label_smoothing must be in [0, 1), got {self.dropout}, "
          f"{self.label_smoothing}"
      )
    self.spec.validate()
    return self


def build_model(cfg: TrainConfig):
  """The Flax module of ``cfg``: its model, kwargs, dropout and input encoding."""
  return models.make_model(
      cfg.model,
      paper_input=cfg.spec.encoding == "paper",
      dropout=float(cfg.dropout),
      **dict(cfg.model_kwargs),
  )


class TrainResult(NamedTuple):
  """A trained model's parameters, per-epoch history, best epoch and throughput, and (for a
  classifier) the calibration chosen on the validation split (``calibration.choose``)."""

  params: Any
  history: list
  best_epoch: int
  examples_per_s: float
  train_time_s: float
  num_params: int
  calibration: Optional[dict] = None
  # the best epoch's ROC AUC on the validation split (bce, both classes there)
  val_auc: Optional[float] = None


def split(key, n: int, val_fraction: float):
  """(train, validation) indices: a random ``val_fraction`` of the examples."""
  perm = np.asarray(jax.random.permutation(key, n))
  n_val = max(1, int(round(n * val_fraction)))
  return perm[n_val:], perm[:n_val]


def split_groups(key, groups, val_fraction: float):
  """(train, validation) indices with whole groups on one side (e.g. every edge of a rollout:
  the copies of one failure that its replans label never straddle the split): a random
  ``val_fraction`` of the groups goes to validation."""
  groups = np.asarray(groups)
  uniq = np.unique(groups)
  if len(uniq) < 2:
    raise ValueError(f"a validation split by group needs at least 2 groups, got {len(uniq)}")
  perm = uniq[np.asarray(jax.random.permutation(key, len(uniq)))]
  n_val = min(max(1, int(round(len(uniq) * val_fraction))), len(uniq) - 1)
  val = np.isin(groups, perm[:n_val])
  return np.nonzero(~val)[0], np.nonzero(val)[0]


def _keys(cfg):
  """(split, init, train) keys of a training run, all from ``cfg.seed``."""
  return jax.random.split(jax.random.key(cfg.seed), 3)


def validation_split(cfg, n: int, groups=None):
  """(train, validation) indices of :func:`fit` for ``n`` examples under ``cfg`` (its seed and
  ``val_fraction``; whole ``groups`` on one side where given): the split a checkpoint's early
  stopping and calibration saw, rebuilt from its config."""
  k_split = _keys(cfg)[0]
  if groups is None:
    return split(k_split, n, cfg.val_fraction)
  return split_groups(k_split, groups, cfg.val_fraction)


def take(batch: EdgeBatch, idx) -> EdgeBatch:
  return jax.tree.map(lambda a: a[idx], batch)


def _targets(batch, cfg: TrainConfig):
  y = batch.label if cfg.loss == "bce" else batch.cost / cfg.spec.cost_scale
  return jnp.asarray(y, jnp.float32)


def class_weight(labels, weights, pos_weight) -> float:
  """The positives' loss weight: for "balanced" the (weighted) negatives over the (weighted)
  positives, 1 for "none", else the number given."""
  y, w = np.asarray(labels), np.asarray(weights, np.float64)
  if pos_weight == "balanced":
    return float(w[y < 0.5].sum()) / max(float(w[y > 0.5].sum()), 1e-12)
  return 1.0 if pos_weight == "none" else float(pos_weight)


def example_weights(y, cfg: TrainConfig, pos_w: float, weights=None):
  """Per-example loss weights: the class weight on positives (bce), times ``weights``."""
  w = jnp.where(y > 0.5, pos_w, 1.0) if cfg.loss == "bce" else jnp.ones_like(y)
  return w if weights is None else w * jnp.asarray(weights, jnp.float32)


def loss_value(apply_fn, params, x, aux, y, w, loss: str, smoothing: float = 0.0, rng=None):
  """The weighted mean loss of a model's ``apply``; with ``rng`` the model runs in training
  mode (dropout on)."""
  if rng is None:
    out = apply_fn({"params": params}, x, aux)
  else:
    out = apply_fn({"params": params}, x, aux, train=True, rngs={"dropout": rng})
  if loss == "bce":
    per = optax.sigmoid_binary_cross_entropy(out, y * (1.0 - smoothing) + 0.5 * smoothing)
  else:
    per = (out - y) ** 2
  return jnp.sum(per * w) / jnp.maximum(jnp.sum(w), 1e-12)


def make_optimizer(cfg: TrainConfig, steps_per_epoch: int = 1):
  """AdamW at ``cfg.learning_rate``, constant or decayed along a cosine over every step (one
  object per setting: a jitted step that holds it in its state is not traced again)."""
  steps = max(1, int(cfg.epochs) * int(steps_per_epoch)) if cfg.schedule == "cosine" else 0
  return _optimizer(float(cfg.learning_rate), steps, float(cfg.weight_decay))


@functools.lru_cache(maxsize=64)
def _optimizer(learning_rate: float, decay_steps: int, weight_decay: float):
  lr = optax.cosine_decay_schedule(learning_rate, decay_steps) if decay_steps else learning_rate
  return optax.adamw(lr, weight_decay=weight_decay)


def batch_sharding(batch_size: int, devices: int = 0):
  """Minibatches split along their first axis over a one-axis mesh ``("batch",)`` of the
  first ``devices`` local devices (0: all); None for one device. Parameters and optimiser
  state stay replicated, so each step is plain data parallelism (XLA all-reduces the
  gradient)."""
  avail = jax.local_devices()
  n = len(avail) if int(devices) == 0 else int(devices)
  if n > len(avail):
    raise ValueError(f"train.devices={devices} exceeds the {len(avail)} local devices")
  if n == 1:
    return None
  if batch_size % n:
    raise ValueError(
        f"train.batch_size={batch_size} must be a multiple of the {n} devices it is split over"
    )
  mesh = jax.sharding.Mesh(np.array(avail[:n]), ("batch",))
  return jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("batch"))


def shard_rows(shard, *arrays):
  """Places each array with its rows split over ``shard``'s devices (None: unchanged), so a
  device holds 1/N of the data. Rows are padded to a multiple of the device count with
  zeros; callers index only the real rows (permutations of ``range(n)``), so the padding is
  never read and results do not depend on the device count."""
  if shard is None:
    return arrays
  n = shard.mesh.size
  out = []
  for a in arrays:
    pad = (-a.shape[0]) % n
    a = jnp.pad(a, ((0, pad),) + ((0, 0),) * (a.ndim - 1)) if pad else a
    out.append(jax.device_put(a, shard))
  return tuple(out)


class Arrays(NamedTuple):
  """Network inputs, targets and loss weights of a set of examples."""

  x: jax.Array
  aux: jax.Array
  y: jax.Array
  w: jax.Array


class StepSettings(NamedTuple):
  """The part of a TrainConfig one optimiser step reads (hashable, a static argument): every
  seed, epoch count and learning rate of one model shares the compiled step."""

  augment: str
  dropout: float
  loss: str
  label_smoothing: float


def step_settings(cfg: TrainConfig) -> StepSettings:
  return StepSettings(cfg.augment, float(cfg.dropout), cfg.loss, float(cfg.label_smoothing))


def train_step(state: train_state.TrainState, data: Arrays, idx, key, cfg, shard=None):
  """One optimiser step on the minibatch ``data[idx]`` (augmented, with dropout, from ``key``
  folded with the step count); ``cfg``: a TrainConfig or its :class:`StepSettings`;
  ``shard``: a :func:`batch_sharding` to split it over devices."""
  b = Arrays(*(a[idx] for a in data))
  if shard is not None:
    b = Arrays(*(jax.lax.with_sharding_constraint(a, shard) for a in b))
  k_aug, k_drop = jax.random.split(jax.random.fold_in(key, state.step))
  xb = augment_inputs(k_aug, b.x, cfg.augment)
  rng = k_drop if cfg.dropout > 0 else None
  l, g = jax.value_and_grad(loss_value, argnums=1)(
      state.apply_fn, state.params, xb, b.aux, b.y, b.w, cfg.loss, cfg.label_smoothing, rng
  )
  return state.apply_gradients(grads=g), l


# one compiled step per model, settings and data shape: the training state's static parts (the
# model's apply, the optimiser) compare equal across fits of one model (ModelApply, and
# make_optimizer's memo), so a model's seeds reuse the first one's program
_train_step = jax.jit(train_step, static_argnames=("cfg", "shard"))
_val_loss = jax.jit(loss_value, static_argnums=(0, 6))


def train_epoch(step_fn, state, data: Arrays, perm, key, batch_size: int):
  """One pass over the (permuted) data, one jitted ``step_fn`` call per minibatch (as the Flax
  examples loop; on XLA's CPU backend a ``lax.scan`` of the same steps ran about 14x slower);
  drops the remainder. Returns the state and the epoch's mean loss."""
  bs = int(batch_size)
  perm = np.asarray(perm)
  nb = perm.shape[0] // bs
  losses = []
  for i in range(nb):
    state, loss = step_fn(state, data, perm[i * bs : (i + 1) * bs], key)
    losses.append(loss)
  return state, jnp.mean(jnp.stack(losses))


@functools.partial(jax.jit, static_argnums=0)
def _apply(model, params, x, aux):
  """``model`` (a hashable Flax module) on one chunk: the parameters are an argument, so every
  checkpoint of one architecture and chunk shape runs through one compiled program."""
  return model.apply({"params": params}, x, aux)


def predict_outputs(model, params, x, aux, batch_size: int = 4096):
  """Raw model outputs (logits or costs) in fixed-size chunks (pads the last)."""
  n = x.shape[0]
  nb = -(-n // batch_size)
  pad = nb * batch_size - n
  xp = jnp.pad(x, ((0, pad),) + ((0, 0),) * (x.ndim - 1))
  ap = jnp.pad(aux, ((0, pad), (0, 0)))
  out = jnp.concatenate(
      [
          _apply(
              model,
              params,
              xp[i * batch_size : (i + 1) * batch_size],
              ap[i * batch_size : (i + 1) * batch_size],
          )
          for i in range(nb)
      ]
  )
  return out[:n]


def create_state(
    cfg: TrainConfig, model, x, aux, key, steps_per_epoch: int
) -> train_state.TrainState:
  """Flax's TrainState of ``model``, initialised from ``key`` on one example."""
  params = model.init(key, x[:1], aux[:1])["params"]
  return train_state.TrainState.create(
      apply_fn=ModelApply(model), params=params, tx=make_optimizer(cfg, steps_per_epoch)
  )


@dataclasses.dataclass(frozen=True)
class ModelApply:
  """``model.apply`` as a value that compares equal for equal modules (a bound ``apply`` of
  two equal modules does not), so a jitted step holding it is not traced again."""

  model: Any

  def __call__(self, variables, *args, **kwargs):
    return self.model.apply(variables, *args, **kwargs)


class Trained(NamedTuple):
  """What :func:`train_loop` found: the best parameters, the history and the timing."""

  params: Any
  history: list
  best_epoch: int
  examples_per_s: float
  train_time_s: float


def train_loop(
    cfg: TrainConfig, state, train: Arrays, val: Arrays, key, shard=None, log=None, rows=None
) -> Trained:
  """Epochs until ``cfg.epochs`` or ``cfg.patience`` epochs without a lower validation loss;
  keeps the parameters of the best one. ``rows``: the indices of the training examples in
  ``train`` (default: every row), so that fits on other subsets of one set of arrays (the
  seeds' validation splits) share one compiled step."""
  rows = np.arange(int(train.y.shape[0])) if rows is None else np.asarray(rows)
  n = len(rows)
  train = Arrays(*shard_rows(shard, *train))
  # the data are arguments (not constants baked into the executables)
  step_fn = functools.partial(_train_step, cfg=step_settings(cfg), shard=shard)
  val_fn = lambda p, d: _val_loss(state.apply_fn, p, *d, cfg.loss)
  k_shuffle, k_epoch = jax.random.split(key)
  best, best_params, best_epoch, bad, history = np.inf, state.params, 0, 0, []
  t_train, seen = 0.0, 0
  for epoch in range(cfg.epochs):
    perm = rows[np.asarray(jax.random.permutation(jax.random.fold_in(k_shuffle, epoch), n))]
    t0 = time.perf_counter()
    state, tl = train_epoch(
        step_fn, state, train, perm, jax.random.fold_in(k_epoch, epoch), cfg.batch_size
    )
    tl = float(tl)
    if epoch > 0:  # epoch 0 includes compilation
      t_train += time.perf_counter() - t0
      seen += (n // cfg.batch_size) * cfg.batch_size
    vl = float(val_fn(state.params, val))
    history.append({"epoch": epoch, "train_loss": tl, "val_loss": vl})
    if log:
      log(f"[{cfg.model}] epoch {epoch:3d} train {tl:.4f} val {vl:.4f}")
    if vl < best - 1e-6:
      best, best_params, best_epoch, bad = vl, state.params, epoch, 0
    else:
      bad += 1
      if bad >= cfg.patience:
        break
  rate = seen / t_train if t_train > 0 else float("nan")
  return Trained(best_params, history, best_epoch, rate, t_train)


def fit(cfg: TrainConfig, data: EdgeBatch, log=None, groups=None, weights=None) -> TrainResult:
  """Trains ``cfg.model`` on ``data`` with a validation split and early stopping; with
  ``groups`` (one id per example, e.g. its rollout) the split keeps each group whole;
  ``weights`` (one per example) multiply the loss terms (after the class balancing). A
  classifier's calibration is fitted on the validation split (``calibration.choose``)."""
  cfg.validate()
  n = int(data.label.shape[0])
  _, k_init, k_train = _keys(cfg)
  tr, va = validation_split(cfg, n, groups)
  if len(tr) < cfg.batch_size:
    raise ValueError(f"train.batch_size={cfg.batch_size} exceeds the {len(tr)} training examples")
  model = build_model(cfg)
  x, aux = make_inputs(data, cfg.spec)
  y = _targets(data, cfg)
  wtr = np.ones(len(tr)) if weights is None else np.asarray(weights, np.float64)[tr]
  w = example_weights(
      y, cfg, class_weight(np.asarray(data.label)[tr], wtr, cfg.pos_weight), weights
  )
  state = create_state(cfg, model, x, aux, k_init, len(tr) // cfg.batch_size)
  shard = batch_sharding(cfg.batch_size, cfg.devices)
  # on N devices the training rows are split over them (the validation rows stay whole on one)
  val = Arrays(x[va], aux[va], y[va], w[va])
  # the whole set's arrays with the training rows' indices: every seed's split one shape
  res = train_loop(cfg, state, Arrays(x, aux, y, w), val, k_train, shard, log, rows=tr)
  calib, val_auc = None, None
  if cfg.loss == "bce":  # Platt scaling of the best model's logits, fitted on the validation split
    logits, yva = predict_outputs(model, res.params, val.x, val.aux), np.asarray(data.label)[va]
    calib = classifier_calibration.choose(logits, yva)
    if 0 < yva.sum() < len(yva):
      val_auc = float(metrics.roc_auc(yva, logits))
  return TrainResult(
      res.params,
      res.history,
      res.best_epoch,
      res.examples_per_s,
      res.train_time_s,
      models.param_count(res.params),
      calib,
      val_auc,
  )


# ---------------------------------------------------------------------------------------
# Checkpoints

CONFIG_FILE = "classifier.json"


def _config_dict(cfg: TrainConfig) -> dict:
  return {**sections.to_dict(cfg), "model_kwargs": dict(cfg.model_kwargs)}


def save_classifier(
    path, params, cfg: TrainConfig, grid: int, extra: Optional[Dict] = None
) -> Path:
  """Writes ``params`` (orbax) and ``classifier.json``: the config, with the input the
  parameters were trained on (``config.input``: grid, channels, scalar inputs, encoding), and
  ``extra`` (e.g. the calibration)."""
  import orbax.checkpoint as ocp

  path = Path(path).absolute()
  path.mkdir(parents=True, exist_ok=True)
  ckpt = path / "params"
  with ocp.StandardCheckpointer() as c:
    c.save(ckpt, params, force=True)
  ch, na = input_dims(cfg.spec)
  conf = {
      **_config_dict(cfg),
      "input": {"grid": int(grid), "channels": ch, "aux": na, "encoding": cfg.spec.encoding},
  }
  meta = {"config": conf, "extra": extra or {}}
  tmp = path / (CONFIG_FILE + ".tmp")
  tmp.write_text(json.dumps(meta, indent=2))
  tmp.replace(path / CONFIG_FILE)
  return path


INPUT_KEYS = ("grid", "channels", "aux", "encoding")


def _model_kwargs(d: dict) -> tuple:
  return tuple(sorted((k, tuple(v) if isinstance(v, list) else v) for k, v in dict(d).items()))


# the keys InputSpec gained after specs were first saved (in checkpoints and run configs),
# each with the value a spec saved without it was trained under: no statistics inputs
SPEC_ADDED = {"stats": False}


def saved_spec(section) -> dict:
  """A saved ``spec`` section (a mapping or ConfigDict) with :data:`SPEC_ADDED`'s values for
  the keys it was saved without; a spec that has them keeps its own."""
  d = section.to_dict() if hasattr(section, "to_dict") else dict(section)
  return {**SPEC_ADDED, **d}


def config_from_dict(d: dict) -> TrainConfig:
  """The TrainConfig of a checkpoint's ``classifier.json`` config (its ``input`` aside), its
  spec read by :func:`saved_spec`."""
  if isinstance(d.get("spec"), dict):
    d = {**d, "spec": saved_spec(d["spec"])}
  return sections.from_section(
      TrainConfig, d, "config", parse={"model_kwargs": _model_kwargs}, ignore=("input",)
  ).validate()


def _checkpoint_input(meta: dict, meta_file) -> dict:
  """The ``config.input`` of a checkpoint's config; one without it (or without one of its
  keys, or with an encoding its spec does not match) is refused by name."""
  inp = meta.get("config", {}).get("input")
  missing = [k for k in INPUT_KEYS if not isinstance(inp, dict) or k not in inp]
  if missing or "encoding" not in meta["config"].get("spec", {}):
    raise ValueError(
        f"classifier config {meta_file} lacks config.input {missing or ''} / config.spec.encoding: "
        f"it was saved without the input it was trained on; train it again"
    )
  if inp["encoding"] != meta["config"]["spec"]["encoding"]:
    raise ValueError(
        f"classifier config {meta_file}: config.input.encoding {inp['encoding']!r} differs from "
        f"config.spec.encoding {meta['config']['spec']['encoding']!r}"
    )
  return inp


def classifier_outputs(cfg: TrainConfig, params, batch):
  """The raw outputs (logits, or scaled costs) of a trained model on an EdgeBatch (jittable)."""
  x, aux = make_inputs(batch, cfg.spec)
  return build_model(cfg).apply({"params": params}, x, aux)


def classifier_apply(cfg: TrainConfig):
  """``apply(bundle, batch) -> probability`` (bce, calibrated by ``bundle["platt"]``) or cost
  (mse) of a model of ``cfg``; ``bundle`` (:func:`load_classifier_bundle`) holds the weights
  and the calibration, so one compiled ``apply`` serves every checkpoint of this config."""

  def apply(bundle, batch):
    out = classifier_outputs(cfg, bundle["params"], batch)
    return (
        classifier_calibration.apply(out, bundle["platt"])
        if cfg.loss == "bce"
        else out * cfg.spec.cost_scale
    )

  return apply


def load_classifier_bundle(path, calibrated: bool = True):
  """``(cfg, bundle)`` of a checkpoint: its config and ``{"params", "platt"}`` (the weights and
  the Platt scaling its training chose; the identity for a checkpoint without one, or with
  ``calibrated=False``), the data :func:`classifier_apply` reads."""
  import orbax.checkpoint as ocp

  from superedge_jax.classifier import shipped

  path = shipped.resolve(path).absolute()  # a folder, or a shipped classifier's name
  meta_file = path / CONFIG_FILE
  if not meta_file.exists():
    raise FileNotFoundError(
        f"classifier config {meta_file} is missing (is {path} a classifier checkpoint?)"
    )
  try:
    meta = json.loads(meta_file.read_text())
    inp = _checkpoint_input(meta, meta_file)
    cfg = config_from_dict(meta["config"])
  except (json.JSONDecodeError, KeyError, TypeError, AttributeError) as e:
    raise ValueError(f"classifier config {meta_file} is corrupt: {e}") from e
  g, ch, na = int(inp["grid"]), int(inp["channels"]), int(inp["aux"])
  if (ch, na) != input_dims(cfg.spec):
    raise ValueError(
        f"classifier config {meta_file}: config.input has {ch} channels / {na} scalars, its spec "
        f"gives {input_dims(cfg.spec)}"
    )
  # the parameters' shapes and dtypes only: nothing is computed or compiled for them
  target = jax.eval_shape(
      build_model(cfg).init, jax.random.key(0), jnp.zeros((1, g, g, ch)), jnp.zeros((1, na))
  )["params"]
  # on this process's first device, whatever the device it was saved from (a GPU's checkpoint
  # restored on a CPU: without a sharding orbax asks for the saved topology)
  here = jax.sharding.SingleDeviceSharding(jax.local_devices()[0])
  target = jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=here), target)
  ckpt = path / "params"
  if not ckpt.exists():
    raise FileNotFoundError(f"classifier parameters {ckpt} are missing")
  try:
    with ocp.StandardCheckpointer() as c:
      params = c.restore(ckpt, target)
  except Exception as e:  # orbax raises several types for damaged files
    raise ValueError(f"classifier parameters {ckpt} could not be restored: {e}") from e
  cal = meta.get("extra", {}).get("calibration") if calibrated else None
  return cfg, {"params": params, "platt": _platt(cal or classifier_calibration.IDENTITY._asdict())}


def _platt(cal: dict) -> classifier_calibration.Platt:
  """A Platt scaling's ``scale`` and ``bias`` as float32 arrays: data of the compiled apply."""
  return classifier_calibration.Platt(jnp.float32(cal["scale"]), jnp.float32(cal["bias"]))


def load_classifier(path, calibrated: bool = True):
  """(predict, cfg, params): ``predict(batch: EdgeBatch) -> probability`` (bce) or cost (mse).
  ``path``: a checkpoint folder or a shipped classifier's name (``classifier.shipped``).
  A classifier's probability is calibrated with the Platt scaling its training chose
  (``extra.calibration`` of its config; a checkpoint without one, or ``calibrated=False``,
  gives the raw sigmoid of the logits)."""
  cfg, bundle = load_classifier_bundle(path, calibrated)
  return predictor(cfg, bundle["params"], bundle["platt"]), cfg, bundle["params"]


def predictor(cfg: TrainConfig, params, platt=None):
  """``predict(batch)`` of a model of ``cfg`` with ``params``, calibrated by ``platt`` (default:
  the identity, the raw sigmoid), through the one compiled apply of its architecture."""
  apply = _compiled_apply(apply_key(cfg))
  bundle = {
      "params": params,
      "platt": _platt(classifier_calibration.IDENTITY._asdict()) if platt is None else platt,
  }
  return lambda batch: apply(bundle, batch)


def apply_key(cfg: TrainConfig) -> TrainConfig:
  """``cfg`` with only the fields :func:`classifier_apply` reads (the model, its kwargs and
  dropout, the loss, the input spec); the training-only ones (seed, epochs, ...) at their
  defaults, so that every checkpoint of one architecture keys one compiled apply."""
  return TrainConfig(
      model=cfg.model,
      model_kwargs=cfg.model_kwargs,
      loss=cfg.loss,
      dropout=cfg.dropout,
      spec=cfg.spec,
  )


@functools.lru_cache(maxsize=64)
def _compiled_apply(cfg: TrainConfig):
  return jax.jit(classifier_apply(cfg))
