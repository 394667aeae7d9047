"""superedge_jax: SuperEdge traversability learning with batched MJX rollouts."""
__version__ = "0.1.0"
