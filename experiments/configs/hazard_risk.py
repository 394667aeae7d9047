"""Config of experiments/hazard_risk.py, defined in ``superedge_jax.navigation.hazards.get_config``
(the fields of ``HazardConfig`` at their defaults)."""

from superedge_jax.navigation.hazards import get_config  # noqa: F401
