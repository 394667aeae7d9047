"""Training edge classifiers with optax: jitted steps, scanned epochs, early stopping, and
orbax checkpoints with the model's config beside them.

``fit(cfg, data)`` trains one model on an ``EdgeBatch`` (it splits off a validation set),
``save_classifier`` / ``load_classifier`` round-trip the trained function:
``load_classifier(path)`` returns a jittable ``predict(batch) -> probability`` (or the
predicted cost for regression) that rebuilds the model from ``classifier.json``.
"""
from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path
from typing import Any, Dict, NamedTuple, Optional

import jax
import jax.numpy as jnp
import numpy as np
import optax

from superedge_jax.classifier import calibration as CAL
from superedge_jax.classifier import models as MD
from superedge_jax.data.batch import EdgeBatch

LOSSES = ("bce", "mse")


@dataclasses.dataclass(frozen=True)
class InputSpec:
  """How an EdgeBatch becomes network input; saved with the checkpoint (same at test time)."""
  height_scale: float = 0.3     # heights are divided by this (m)
  use_counts: bool = True       # second channel: log(1 + count) / log(1 + count_scale)
  count_scale: float = 8.0
  distance_scale: float = 5.0   # aux input: distance / distance_scale
  cost_scale: float = 10000.0   # regression targets: cost / cost_scale


def make_inputs(batch, spec: InputSpec):
  # jnp, not NumPy: a dataset loaded from disk holds NumPy (and float16) arrays, which the
  # jitted training steps could not index with traced batch indices
  x = jnp.asarray(batch.heights, jnp.float32)[..., None] / spec.height_scale
  if spec.use_counts:
    c = jnp.log1p(jnp.asarray(batch.counts, jnp.float32)) / jnp.log1p(spec.count_scale)
    x = jnp.concatenate([x, c[..., None]], axis=-1)
  aux = (jnp.asarray(batch.distance, jnp.float32) / spec.distance_scale)[:, None]
  return x.astype(jnp.float32), aux.astype(jnp.float32)


@dataclasses.dataclass(frozen=True)
class TrainConfig:
  """Classifier training: model, loss, class weighting, optimiser, epochs and early stopping."""
  model: str = "cnn"
  model_kwargs: tuple = ()
  loss: str = "bce"
  pos_weight: Any = "balanced"  # "none", "balanced" or a float
  learning_rate: float = 1e-3
  weight_decay: float = 1e-4
  batch_size: int = 128
  epochs: int = 30
  patience: int = 5
  val_fraction: float = 0.2
  seed: int = 0
  devices: int = 0              # data-parallel over this many local devices (0: all of them)
  spec: InputSpec = InputSpec()

  def validate(self):
    if self.model not in MD.MODELS:
      raise ValueError(f"train.model: unknown model {self.model!r}; known: {sorted(MD.MODELS)}")
    if self.loss not in LOSSES:
      raise ValueError(f"train.loss must be one of {LOSSES}, got {self.loss!r}")
    if not (self.pos_weight in ("none", "balanced") or (isinstance(self.pos_weight, (int, float)) and self.pos_weight > 0)):
      raise ValueError(f"train.pos_weight must be 'none', 'balanced' or > 0, got {self.pos_weight!r}")
    for name in ("batch_size", "epochs"):
      if int(getattr(self, name)) < 1:
        raise ValueError(f"train.{name} must be >= 1, got {getattr(self, name)}")
    if not 0 < self.val_fraction < 1:
      raise ValueError(f"train.val_fraction must be in (0, 1), got {self.val_fraction}")
    if not self.learning_rate > 0:
      raise ValueError(f"train.learning_rate must be > 0, got {self.learning_rate}")
    if int(self.devices) < 0:
      raise ValueError(f"train.devices must be >= 0 (0: all local devices), got {self.devices}")
    return self


class TrainState(NamedTuple):
  """Parameters, optimiser state and step count during training."""
  params: Any
  opt_state: Any
  step: jax.Array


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


def take(batch: EdgeBatch, idx) -> EdgeBatch:
  return jax.tree.map(lambda a: a[idx], batch)


def _targets(batch, cfg: TrainConfig):
  y = batch.label if cfg.loss == "bce" else batch.cost / cfg.spec.cost_scale
  return jnp.asarray(y, jnp.float32)


def _example_weights(y, cfg: TrainConfig, pos_w: float):
  if cfg.loss != "bce":
    return jnp.ones_like(y)
  return jnp.where(y > 0.5, pos_w, 1.0)


def loss_value(model, params, x, aux, y, w, loss: str):
  out = model.apply({"params": params}, x, aux)
  if loss == "bce":
    per = optax.sigmoid_binary_cross_entropy(out, y)
  else:
    per = (out - y) ** 2
  return jnp.sum(per * w) / jnp.maximum(jnp.sum(w), 1e-12)


def make_optimizer(cfg: TrainConfig):
  return optax.adamw(cfg.learning_rate, weight_decay=cfg.weight_decay)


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
    raise ValueError(f"train.batch_size={batch_size} must be a multiple of the {n} devices it is split over")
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


def train_epoch(model, tx, loss: str, batch_size: int, state: TrainState, x, aux, y, w, perm, shard=None):
  """One pass over the (permuted) data as a ``lax.scan`` of jitted steps; drops the remainder.
  ``shard``: a :func:`batch_sharding` to split each minibatch over devices."""
  nb = perm.shape[0] // batch_size
  idx = perm[: nb * batch_size].reshape(nb, batch_size)

  def step(st, ib):
    xb, ab, yb, wb = x[ib], aux[ib], y[ib], w[ib]
    if shard is not None:
      xb, ab, yb, wb = (jax.lax.with_sharding_constraint(a, shard) for a in (xb, ab, yb, wb))
    l, g = jax.value_and_grad(loss_value, argnums=1)(model, st.params, xb, ab, yb, wb, loss)
    upd, opt = tx.update(g, st.opt_state, st.params)
    return TrainState(optax.apply_updates(st.params, upd), opt, st.step + 1), l

  state, losses = jax.lax.scan(step, state, idx)
  return state, jnp.mean(losses)


def predict_outputs(model, params, x, aux, batch_size: int = 4096):
  """Raw model outputs (logits or costs) in fixed-size chunks (pads the last)."""
  n = x.shape[0]
  nb = -(-n // batch_size)
  pad = nb * batch_size - n
  xp = jnp.pad(x, ((0, pad),) + ((0, 0),) * (x.ndim - 1))
  ap = jnp.pad(aux, ((0, pad), (0, 0)))
  f = jax.jit(lambda xx, aa: model.apply({"params": params}, xx, aa))
  out = jnp.concatenate([f(xp[i * batch_size:(i + 1) * batch_size], ap[i * batch_size:(i + 1) * batch_size])
                         for i in range(nb)])
  return out[:n]


def fit(cfg: TrainConfig, data: EdgeBatch, log=None, groups=None, weights=None) -> TrainResult:
  """Trains ``cfg.model`` on ``data`` with a validation split and early stopping; with
  ``groups`` (one id per example, e.g. its rollout) the split keeps each group whole;
  ``weights`` (one per example) multiply the loss terms (after the class balancing)."""
  cfg.validate()
  n = int(data.label.shape[0])
  k_split, k_init, k_shuffle = jax.random.split(jax.random.key(cfg.seed), 3)
  tr, va = split(k_split, n, cfg.val_fraction) if groups is None else split_groups(k_split, groups, cfg.val_fraction)
  if len(tr) < cfg.batch_size:
    raise ValueError(f"train.batch_size={cfg.batch_size} exceeds the {len(tr)} training examples")
  model = MD.make_model(cfg.model, **dict(cfg.model_kwargs))
  x, aux = make_inputs(data, cfg.spec)
  y = _targets(data, cfg)
  ytr = np.asarray(data.label)[tr]
  wtr = np.ones(len(tr)) if weights is None else np.asarray(weights, np.float64)[tr]
  if cfg.pos_weight == "balanced":  # the (weighted) negatives over the (weighted) positives
    pos_w = float(wtr[ytr < 0.5].sum()) / max(float(wtr[ytr > 0.5].sum()), 1e-12)
  elif cfg.pos_weight == "none":
    pos_w = 1.0
  else:
    pos_w = float(cfg.pos_weight)
  w = _example_weights(y, cfg, pos_w)
  if weights is not None:
    w = w * jnp.asarray(weights, jnp.float32)
  tx = make_optimizer(cfg)
  params = model.init(k_init, x[:1], aux[:1])["params"]
  state = TrainState(params, tx.init(params), jnp.int32(0))
  shard = batch_sharding(cfg.batch_size, cfg.devices)
  # the data are arguments (not constants baked into the executables); on N devices the
  # training rows are split over them (the validation rows stay whole on one device)
  train_arrays = shard_rows(shard, x[tr], aux[tr], y[tr], w[tr])
  val_arrays = (x[va], aux[va], y[va], w[va])
  epoch_jit = jax.jit(lambda st, p, d: train_epoch(model, tx, cfg.loss, cfg.batch_size, st, *d, p, shard))
  val_jit = jax.jit(lambda p, d: loss_value(model, p, *d, cfg.loss))
  epoch_fn = lambda st, p: epoch_jit(st, p, train_arrays)  # noqa: E731
  val_fn = lambda p: val_jit(p, val_arrays)  # noqa: E731
  best, best_params, best_epoch, bad, history = np.inf, params, 0, 0, []
  t_train, seen = 0.0, 0
  for epoch in range(cfg.epochs):
    perm = jax.random.permutation(jax.random.fold_in(k_shuffle, epoch), len(tr))
    t0 = time.perf_counter()
    state, tl = epoch_fn(state, perm)
    tl = float(tl)
    dt = time.perf_counter() - t0
    if epoch > 0:  # epoch 0 includes compilation
      t_train += dt
      seen += (len(tr) // cfg.batch_size) * cfg.batch_size
    vl = float(val_fn(state.params))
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
  calib = None
  if cfg.loss == "bce":  # Platt scaling of the best model's logits, fitted on the validation split
    val_logits = predict_outputs(model, best_params, x[va], aux[va])
    calib = CAL.choose(val_logits, np.asarray(data.label)[va])
  return TrainResult(best_params, history, best_epoch, rate, t_train, MD.param_count(best_params), calib)


# ---------------------------------------------------------------------------------------
# Checkpoints

CONFIG_FILE = "classifier.json"


def _config_dict(cfg: TrainConfig) -> dict:
  d = dataclasses.asdict(cfg)
  d["model_kwargs"] = dict(cfg.model_kwargs)
  return d


def save_classifier(path, params, cfg: TrainConfig, extra: Optional[Dict] = None) -> Path:
  import orbax.checkpoint as ocp
  path = Path(path).absolute()
  path.mkdir(parents=True, exist_ok=True)
  ckpt = path / "params"
  with ocp.StandardCheckpointer() as c:
    c.save(ckpt, params, force=True)
  meta = {"config": _config_dict(cfg), "extra": extra or {}}
  tmp = path / (CONFIG_FILE + ".tmp")
  tmp.write_text(json.dumps(meta, indent=2))
  tmp.replace(path / CONFIG_FILE)
  return path


def config_from_dict(d: dict) -> TrainConfig:
  d = dict(d)
  d["spec"] = InputSpec(**d["spec"])
  d["model_kwargs"] = tuple(sorted((k, tuple(v) if isinstance(v, list) else v) for k, v in d["model_kwargs"].items()))
  return TrainConfig(**d).validate()


def load_classifier(path, calibrated: bool = True):
  """(predict, cfg, params): ``predict(batch: EdgeBatch) -> probability`` (bce) or cost (mse).
  A classifier's probability is calibrated with the Platt scaling its training chose
  (``extra.calibration`` of its config; a checkpoint without one, or ``calibrated=False``,
  gives the raw sigmoid of the logits)."""
  import orbax.checkpoint as ocp
  path = Path(path).absolute()
  meta_file = path / CONFIG_FILE
  if not meta_file.exists():
    raise FileNotFoundError(f"classifier config {meta_file} is missing (is {path} a classifier checkpoint?)")
  try:
    meta = json.loads(meta_file.read_text())
    cfg = config_from_dict(meta["config"])
  except (json.JSONDecodeError, KeyError, TypeError) as e:
    raise ValueError(f"classifier config {meta_file} is corrupt: {e}") from e
  model = MD.make_model(cfg.model, **dict(cfg.model_kwargs))
  g = int(meta.get("extra", {}).get("grid", 16))
  ch = 2 if cfg.spec.use_counts else 1
  target = model.init(jax.random.key(0), jnp.zeros((1, g, g, ch)), jnp.zeros((1, 1)))["params"]
  target = jax.tree.map(ocp.utils.to_shape_dtype_struct, target)
  ckpt = path / "params"
  if not ckpt.exists():
    raise FileNotFoundError(f"classifier parameters {ckpt} are missing")
  try:
    with ocp.StandardCheckpointer() as c:
      params = c.restore(ckpt, target)
  except Exception as e:  # orbax raises several types for damaged files
    raise ValueError(f"classifier parameters {ckpt} could not be restored: {e}") from e

  cal = meta.get("extra", {}).get("calibration") if calibrated else None
  platt = CAL.Platt(jnp.float32(cal["scale"]), jnp.float32(cal["bias"])) if cal else CAL.IDENTITY

  @jax.jit
  def predict(batch):
    x, aux = make_inputs(batch, cfg.spec)
    out = model.apply({"params": params}, x, aux)
    return CAL.apply(out, platt) if cfg.loss == "bce" else out * cfg.spec.cost_scale

  return predict, cfg, params
