"""What a trained classifier predicts over each kind of tile of a tiled distribution
(``nav_test``), with every field fully observed: the upper bound of what the navigation can
avoid. Each graph edge is binned from the field's grid vertices (every vertex a point), its
reference height the ground under its first node plus the standing base height, at zero
distance from the robot; an edge belongs to a tile kind when it crosses that kind's tiles
and only flat ones besides.

  python -m experiments.hazard_risk --config.classifier=runs/gpu/studies/all/checkpoints/cnn --config.fields=16

With ``--config.observe_from=1,2,3`` each kind's edges are also judged as the lidar of a robot walking
at them from that far sees them (``approach_observation``), with the share whose observed
heights show a rise or drop, against the share whose ground has one.
"""

from experiments.common import config_main, define_config, run_app
from superedge_jax.navigation import hazards

_CONFIG = define_config("experiments/configs/hazard_risk.py")
main = config_main(
    _CONFIG, "hazard_risk", hazards.run_and_write, lambda res: f"{len(res['rows'])} tile kinds"
)

if __name__ == "__main__":
  run_app(main)
