"""Renders a grid of terrain previews (family x difficulty) to a PNG.

python -m experiments.preview_terrain --config.out=runs/terrain_preview.png --config.difficulties=0.25,0.5,1.0
"""

import ml_collections

from experiments.common import define_config, run_app
from superedge_jax.sim.terrain.preview import preview

_CONFIG = define_config(
    ml_collections.ConfigDict(
        {
            "out": "runs/terrain_preview.png",
            "difficulties": "0.25,0.5,1.0",
            "seed": 0,
            "distribution": "train",
        }
    )
)


def main(argv):
  del argv
  c = _CONFIG.value
  try:
    diffs = tuple(float(x) for x in str(c.difficulties).split(","))
  except ValueError:
    raise SystemExit(
        f"preview_terrain: error: config.difficulties={c.difficulties!r}: comma-separated numbers"
    )
  print(f"terrain preview written to {preview(c.out, diffs, int(c.seed), c.distribution)}")


if __name__ == "__main__":
  run_app(main)
