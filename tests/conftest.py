import os
import tempfile

# headless offscreen rendering for the main job's video (mujoco reads this at import)
os.environ.setdefault("MUJOCO_GL", "egl")

# the suite compiles far more than it runs: LLVM's optimisation level 0 and XLA:CPU's loop
# emitters instead of its fusion emitters cut its compile time (measured on a 2-core CPU: 57 ->
# 37 s for the SuperEdge collector's test with level 0; the tiny main job with an empty compile
# cache 95-105 s with level 0 alone, 76-79 s with both), and so does leaving out XLA's
# while-loop passes, which move and prune code without changing its arithmetic (the tiny
# collector's compile at level 0: 35.1 -> 26.7 s and 34.7 -> 31.1 s); set before jax starts its
# backend, inherited by the tests' subprocesses
_FLAGS = (
    "--xla_backend_optimization_level=0",
    "--xla_cpu_use_fusion_emitters=false",
    "--xla_disable_hlo_passes=while-loop-invariant-code-motion,simplify-while-loops,"
    "while-loop-constant-sinking",
)
_flags = os.environ.get("XLA_FLAGS", "")
os.environ["XLA_FLAGS"] = " ".join(
    [_flags] + [f for f in _FLAGS if f.split("=")[0] not in _flags]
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


# files whose tests build the same compiled programs run on one worker (pytest-xdist's
# loadgroup; every other file is a group of its own, as under loadfile), so that each program
# is traced and compiled once per worker process (rollout.collect keeps the last few): the
# tiny main job's collector of test_pipeline's stand-in policy, and test_collect's standing one
SHARED = {
    "test_pipeline.py": "tiny_main_job",
    "test_campaign.py": "tiny_main_job",
    "test_collect.py": "standing",
    "test_label_bound.py": "standing",
}


# the heaviest groups first (about 250-460 s each on the 2-core CPU, a whole-suite run), so that
# the two workers end together; every other file after them, in the usual order
FIRST = (
    "tiny_main_job",
    "standing",
    "test_nav_study.py",
    "test_navigate_run.py",
    "test_navigate.py",
    "test_faults.py",
    "test_models.py",
    "test_lidar.py",
)


def _group(item) -> str:
  return SHARED.get(item.path.name, item.path.name)


def pytest_collection_modifyitems(config, items):
  import pytest

  for item in items:
    if item.get_closest_marker("xdist_group") is None:
      item.add_marker(pytest.mark.xdist_group(_group(item)))
  rank = {g: i for i, g in enumerate(FIRST)}
  items.sort(key=lambda item: rank.get(_group(item), len(FIRST)))  # stable: files stay whole
