"""Presets of the staged navigation study: ``--config=experiments/configs/nav_study.py:<preset>``
with preset one of tiny, cpu (default), gpu; defined in superedge_studies/nav_study.py."""

from superedge_studies.nav_study import get_config  # noqa: F401
