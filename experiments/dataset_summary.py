"""Print (and save as summary.json beside it) a dataset's counts and positive fractions.

python -m experiments.dataset_summary --config.path=runs/collect/dataset
"""

import ml_collections

from experiments.common import define_config, run_app
from superedge_jax.data.dataset import write_summary
from superedge_jax.rollout.collect import OUTCOMES

_CONFIG = define_config(ml_collections.ConfigDict({"path": ""}))


def main(argv):
  del argv
  if not _CONFIG.value.path:
    raise SystemExit("dataset_summary: error: config.path: a dataset folder or chunk is required")
  try:
    write_summary(_CONFIG.value.path, OUTCOMES)
  except (ValueError, FileNotFoundError) as e:
    raise SystemExit(f"dataset_summary: error: {e}") from None


if __name__ == "__main__":
  run_app(main)
