"""Config of experiments/nav_pool.py, defined in ``superedge_jax.navigation.pool.get_config``."""

from superedge_jax.navigation.pool import get_config  # noqa: F401
