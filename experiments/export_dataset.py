"""Copy whole rollouts of a dataset into a few compressed chunks under a size limit (float16
heights, narrow integer counts), e.g. to carry a GPU-collected dataset off its machine.

  python -m experiments.export_dataset --config.src=runs/collect/dataset --config.dst=out/train \
      --config.max_mb=15.5 --config.files=5
"""

import json

import ml_collections

from experiments.common import define_config, run_app
from superedge_jax.data.dataset import export_compact

_CONFIG = define_config(
    ml_collections.ConfigDict({"src": "", "dst": "", "max_mb": 15.5, "files": 1})
)


def main(argv):
  del argv
  c = _CONFIG.value
  if not c.src or not c.dst:
    raise SystemExit(
        "export_dataset: error: config.src and config.dst: a dataset folder and an output folder"
    )
  try:
    print(json.dumps(export_compact(c.src, c.dst, float(c.max_mb), int(c.files)), indent=2))
  except (ValueError, FileNotFoundError) as e:
    raise SystemExit(f"export_dataset: error: {e}") from None


if __name__ == "__main__":
  run_app(main)
