import os
import tempfile

# headless offscreen rendering for the main job's video (mujoco reads this at import)
os.environ.setdefault("MUJOCO_GL", "egl")

# the suite compiles far more than it runs: LLVM's optimisation level 0 cuts its XLA:CPU time by
# about a third (measured on a 2-core CPU: 57 -> 37 s for the SuperEdge collector's test, 79 ->
# 50 s for two lidar tests); set before jax starts its backend, inherited by the tests' subprocesses
if "xla_backend_optimization_level" not in os.environ.get("XLA_FLAGS", ""):
  os.environ["XLA_FLAGS"] = (
      os.environ.get("XLA_FLAGS", "") + " --xla_backend_optimization_level=0"
  ).strip()

# one persistent compile cache for the whole run (both xdist workers): the tests that build
# the same collector program (the tiny preset's, under other tests' names) compile it once
_RUN = os.environ.get("PYTEST_XDIST_TESTRUNUID") or str(os.getpid())
os.environ.setdefault(
    "SUPEREDGE_JAX_CACHE", os.path.join(tempfile.gettempdir(), f"superedge_jax_tests_{_RUN}")
)


def pytest_configure(config):
  from superedge_jax.pipeline.cache import enable_compile_cache

  enable_compile_cache(os.environ["SUPEREDGE_JAX_CACHE"])
