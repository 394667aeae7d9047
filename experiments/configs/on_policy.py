"""Presets of the on-policy data rounds: ``--config=experiments/configs/on_policy.py:<preset>``
with preset one of tiny, cpu (default), gpu; defined in superedge_studies/on_policy.py."""

from superedge_studies.on_policy import get_config  # noqa: F401
