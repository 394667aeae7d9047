"""A trained classifier as the planner's edge model (``navigate.EdgeModel``)."""
from __future__ import annotations

import jax.numpy as jnp

from superedge_jax.data.batch import EdgeBatch
from superedge_jax.planning.risk import EdgeModel


def classifier_edge_model(predict_batch) -> EdgeModel:
  """Wraps ``train.load_classifier``'s ``predict(EdgeBatch)`` (a probability model)."""
  def predict(h, c, d):
    z = jnp.zeros(h.shape[0])
    return predict_batch(EdgeBatch(h, c, z, z, z.astype(jnp.int32), d))

  return EdgeModel(predict)
