"""Training edge classifiers with optax: the training config, validation splits, losses, the
optimiser, sharding, jitted steps and the epoch loop with early stopping.

``fit(cfg, data)`` trains one model on an ``EdgeBatch`` (it splits off a validation set); the
input encoding is ``classifier.encoding``'s, the checkpoints ``classifier.checkpoints``'.
"""

from __future__ import annotations

import dataclasses
import functools
import time
from typing import Any, NamedTuple, Optional

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax.training import train_state

from superedge_jax.classifier.encoding import AUGMENTS, InputSpec, augment_inputs, make_inputs
from superedge_jax.classifier import calibration as classifier_calibration
from superedge_jax.classifier import metrics
from superedge_jax.classifier import models
from superedge_jax.data.batch import EdgeBatch

LOSSES = ("bce", "mse")
SCHEDULES = ("constant", "cosine")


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
