"""Presets of the GPU campaign: ``--config=experiments/configs/campaign.py:<preset>`` with
preset one of gpu (default), tiny; defined in superedge_studies/campaign.py."""

from superedge_studies.campaign import get_config  # noqa: F401
