"""Pool navigation runs of several seeds and compare two planners on the paired rollouts
(``superedge_jax.navigation.pool``).

  python -m experiments.nav_pool --config.runs=runs/nav_s0,runs/nav_s1,runs/nav_s2 --config.planner=superedge
  python -m experiments.nav_pool --config.runs=... --config.planner=superedge_w20 --config.out=pooled.json
  python -m experiments.nav_pool --config.runs=runs/counts/nav_s0,runs/counts/nav_s1 --config.planner=superedge \
    --config.baseline=superedge --config.baseline_runs=runs/base/nav_s0,runs/base/nav_s1   # two classifiers

``runs``: the ``resume_dir`` folders of ``experiments.navigate`` runs that differ only in
``seed`` (and ``envs``, ``env_chunks``); every key: ``experiments/configs/nav_pool.py``.
"""

from experiments.common import define_config, provenance, run_app
from superedge_jax.navigation import pool

_CONFIG = define_config("experiments/configs/nav_pool.py")


def main(argv):
  del argv
  try:
    pool.pool_config(_CONFIG.value, meta=provenance())
  except (ValueError, FileNotFoundError) as e:
    raise SystemExit(f"nav_pool: error: {e}") from None


if __name__ == "__main__":
  run_app(main)
