"""Classifier checkpoints: orbax parameters with ``classifier.json`` (the model's training
config, its input settings and calibration) beside them; ``load_classifier(path)`` rebuilds a
jittable ``predict(batch) -> probability`` (or the predicted cost of a regression), through one
compiled apply per architecture."""

from __future__ import annotations

import functools
import json
from pathlib import Path
from typing import Dict, Optional

import jax
import jax.numpy as jnp

from superedge_jax.classifier import calibration as classifier_calibration
from superedge_jax.classifier.encoding import input_dims, make_inputs
from superedge_jax.classifier.train import TrainConfig, build_model
from superedge_jax.core import sections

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
