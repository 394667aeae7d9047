"""Presets of the label-noise bound: ``--config=experiments/configs/label_bound.py:<preset>``
with preset one of tiny, cpu (default), gpu; defined in superedge_studies/label_bound.py."""

from superedge_studies.label_bound import get_config  # noqa: F401
