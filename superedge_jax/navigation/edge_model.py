"""A trained classifier as the planner's edge model (``planning.risk.EdgeModel``)."""

from __future__ import annotations


from superedge_jax.classifier import checkpoints as classifier_checkpoints


from superedge_jax.classifier import train
from superedge_jax.data.batch import unlabelled_batch
from superedge_jax.planning.risk import EdgeModel, fixed_edge_model


def classifier_edge_model(predict_batch) -> EdgeModel:
  """Wraps a ``predict(EdgeBatch)`` (e.g. ``classifier_checkpoints.load_classifier``'s) as a model without
  parameters: its weights are constants of every program it enters."""
  return fixed_edge_model(lambda h, c, d: predict_batch(unlabelled_batch(h, c, d)))


def apply_edge_model(cfg: train.TrainConfig) -> EdgeModel:
  """The edge model of every checkpoint of config ``cfg``, without parameters yet: give them
  with ``_replace(params=bundle)`` or as the planner's ``params``."""
  apply = classifier_checkpoints.classifier_apply(cfg)
  return EdgeModel(lambda bundle, h, c, d: apply(bundle, unlabelled_batch(h, c, d)))


def load_edge_model(path, calibrated: bool = True):
  """``(EdgeModel, cfg)`` of a checkpoint: its weights and calibration as the model's
  ``params`` (data of the compiled planner, so that checkpoints of one config share it)."""
  cfg, bundle = classifier_checkpoints.load_classifier_bundle(path, calibrated)
  return apply_edge_model(cfg)._replace(params=bundle), cfg
