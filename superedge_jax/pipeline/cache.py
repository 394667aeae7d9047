"""JAX's persistent compilation cache, on by default for the scripts and the main job."""

from __future__ import annotations

import os

import jax


def enable_compile_cache(path: str = "") -> str:
  """Caches compiled programs in ``path`` (default ``$SUPEREDGE_JAX_CACHE`` or
  ``~/.cache/superedge_jax/jax``), so a second run of a script skips recompiling."""
  path = (
      path
      or os.environ.get("SUPEREDGE_JAX_CACHE")
      or os.path.expanduser("~/.cache/superedge_jax/jax")
  )
  os.makedirs(path, exist_ok=True)
  jax.config.update("jax_compilation_cache_dir", path)
  jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
  return path
