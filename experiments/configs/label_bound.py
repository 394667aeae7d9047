"""Presets of the label-noise bound: ``--config=experiments/configs/label_bound.py:<preset>``
with preset one of tiny, cpu (default), gpu; defined in superedge_jax/pipeline/label_bound.py."""

from superedge_jax.pipeline.label_bound import get_config  # noqa: F401
