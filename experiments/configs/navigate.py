"""Config of experiments/navigate.py: the fields of
``superedge_jax.navigation.study.NavigationConfig`` at their defaults (defined there, in
``get_config``), the swept ones as comma lists: ``--config.risk_weight=4,20``."""

from superedge_jax.navigation.study import get_config  # noqa: F401
