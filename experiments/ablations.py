"""The paper's proposed studies as config switches of the main job: one run folder per variant,
then a table of test AUC / AP per model (and, with ``--nav_envs``, the navigation comparison
with each variant's CNN (``nav_model``) under that variant's own collection settings).

  python -m experiments.ablations --preset=gpu --root=runs/ablations --nav_envs=1024
  python -m experiments.ablations --preset=tiny --variants=base,no_counts --root=/tmp/abl   # CPU smoke
  python -m experiments.ablations --preset=gpu --variants=base,fall_labels --nav_envs=1024 \
    --nav_args="--terrain=nav_test --risk_weight=20"

Variants (``--variants``, comma-separated; ``base`` is the preset itself):
  voxel, small_memory, voxel_small_memory   point memory: voxel pruning / a quarter of the capacity
  large_memory                              four times the capacity (65,536 points)
  edge_frame                                edge-aligned patches instead of world-aligned
  no_counts                                 without the point-count channel (changes the models that
                                            read it, rescnn; the paper's models read heights only)
  counts_cnn                                the paper's CNN over heights and the point-count channel
                                            (model cnn_counts, from base's dataset) against base's cnn
  nodes_200, nodes_800                      graph resolution (the preset has 400 nodes)
  regression                                cost regression (MSE) of the failure cost instead of fall
                                            classification
  energy_regression, tracking_regression    regression of the energy per metre of edge / the mean
                                            speed-tracking error on it (both with the failure's cost
                                            left out); navigation reads a regression's predicted cost
                                            through navigate's --cost_offset / --cost_scale defaults
  fall_labels                               trained and tested on fall-only labels (a stuck
                                            rollout's edges negative), from the same dataset
  blame_labels                              trained and tested on blame labels (rollout.blame: each
                                            failure once, on the edge of the plan that led there)
  privileged                                the same models trained and tested on the terrain's own
                                            heights over each edge (every cell known): the ceiling
                                            that the observation sets, on the same edges and labels
  with_pits                                 collected on ``train_pits``: the training terrains plus
                                            trenches and pits of other sizes than the test sets'
  lidar_pitch20                             the lidar tilted forward by 20 deg (sees the ground from
                                            0.6 m ahead of the base instead of 2.3 m, and less far)
  pits_pitch20                              both: collected on ``train_pits`` with the lidar tilted 20 deg
  cameras                                   the four depth cameras alone (perception.cameras) instead
                                            of the lidar
  lidar_cameras                             the lidar and the depth cameras, into one point memory
Variants combine with ``+`` (``pits_pitch20+voxel+edge_frame``: every part's switches; two parts
that set one key to different values are an error). Variants that change only training (no_counts,
counts_cnn, the regressions, fall_labels, privileged) reuse ``base``'s dataset (a symbolic link), and a combination reuses
the dataset of its other parts (``voxel+no_counts`` trains on ``voxel``'s), so that variant runs
first whenever one of them is asked for. Every variant's
folder resumes like the main job (finished chunks are kept), and a finished variant is not
re-run; asked for more models (``--set models=...``) it trains only the new ones; any other change
to a finished variant's settings is an error naming it. Navigation writes
``<variant>/nav_<model>.json`` (resume folder ``nav_<model>/``); the naive planner's results are
shared between a variant's models. Writes ``<root>/ablations.json`` and ``<root>/ablations.md``.
"""
import argparse

from superedge_jax.pipeline import ablations as AB
from superedge_jax.pipeline.ablations import *  # noqa: F401,F403  (the variants and helpers, for notebooks)


def main(argv=None):
  ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  ap.add_argument("--preset", default="cpu_demo")
  ap.add_argument("--variants", default=",".join(AB.VARIANTS))
  ap.add_argument("--root", default="runs/ablations")
  ap.add_argument("--set", action="append", default=[], help="key=value for every variant, e.g. collect.num_envs=2048")
  ap.add_argument("--nav_envs", type=int, default=0, help="navigation envs per variant (0: no navigation)")
  ap.add_argument("--nav_replans", type=int, default=60)
  ap.add_argument("--nav_args", default="", help="navigate config keys for every variant, space-separated, e.g. "
                                                 "'--terrain=nav_test --risk_weight=20' (one weight, one threshold)")
  a = ap.parse_args(argv)
  try:
    nav = AB.nav_settings(a.nav_args.split(), a.nav_envs, a.nav_replans) if a.nav_envs > 0 else None
  except ValueError as e:
    raise SystemExit(str(e)) from None
  rows = AB.run_ablations(a.preset, a.root, [v.strip() for v in a.variants.split(",") if v.strip()], a.set, nav,
                          log=lambda s: print(s, flush=True))
  print(AB.table(rows))


if __name__ == "__main__":
  main()
