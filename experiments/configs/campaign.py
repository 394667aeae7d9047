"""Presets of the GPU campaign: ``--config=experiments/configs/campaign.py:<preset>`` with
preset one of gpu (default), tiny; defined in superedge_jax/pipeline/campaign.py."""

from superedge_jax.pipeline.campaign import get_config  # noqa: F401
