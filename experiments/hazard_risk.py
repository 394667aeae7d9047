"""What a trained classifier predicts over each kind of tile of a tiled distribution
(``nav_test``), with every field fully observed: the upper bound of what the navigation can
avoid. Each graph edge is binned from the field's grid vertices (every vertex a point), its
reference height the ground under its first node plus the standing base height, at zero
distance from the robot; an edge belongs to a tile kind when it crosses that kind's tiles
and only flat ones besides.

  python -m experiments.hazard_risk --classifier=runs/gpu/studies/all/checkpoints/cnn --fields=16

With ``--observe_from=1,2,3`` each kind's edges are also judged as the lidar of a robot walking
at them from that far sees them (``approach_observation``), with the share whose observed
heights show a rise or drop, against the share whose ground has one.
"""
import argparse

from experiments.common import write_json
from superedge_jax.navigation import hazards as HZ


def main(argv=None):
  ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  ap.add_argument("--classifier", required=True, help="classifier checkpoint folder (bce)")
  ap.add_argument("--terrain", default="nav_test", help="a distribution of one tiled mixture component")
  ap.add_argument("--fields", type=int, default=16)
  ap.add_argument("--seed", type=int, default=7)
  ap.add_argument("--out", default=None)
  ap.add_argument("--config_from", default=None,
                  help="the classifier's run folder or config.json: its graph and edge settings (R, G) instead of the defaults")
  ap.add_argument("--observe_from", default="",
                  help="comma-separated distances (m): also judge each kind's edges as seen by the lidar of a "
                       "robot walking at them from that far (approach_observation), not fully observed")
  ap.add_argument("--scans", type=int, default=4, help="with --observe_from: revolutions, 0.5 m apart")
  ap.add_argument("--edges_per_kind", type=int, default=200, help="with --observe_from: edges drawn per tile kind")
  ap.add_argument("--lidar_pitch_deg", type=float, default=None,
                  help="with --observe_from: the lidar tilted forward by this much (the classifier saw a level one)")
  a = ap.parse_args(argv)
  try:
    distances = tuple(float(x) for x in a.observe_from.split(",") if x.strip())
  except ValueError:
    raise SystemExit(f"--observe_from={a.observe_from!r} must be comma-separated distances in metres") from None
  flags = {k: v for k, v in vars(a).items() if k not in ("out", "observe_from")}
  try:
    res = HZ.hazard_table(HZ.HazardConfig(**flags, observe_from=distances), log=lambda s: print(s, flush=True))
  except ValueError as e:
    raise SystemExit(str(e)) from None
  if a.out:
    write_json(a.out, {"config": vars(a), **res})


if __name__ == "__main__":
  main()
