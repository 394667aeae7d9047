"""The paper's proposed studies as config switches of the main job: one run folder per variant,
then a table of test AUC / AP per model (and, with ``--config.nav.envs`` > 0, the navigation
comparison with each variant's CNN (``nav_model``) under that variant's own collection settings).

  python -m experiments.ablations --config=experiments/configs/ablations.py:gpu --config.root=runs/ablations \
    --config.nav.envs=1024
  python -m experiments.ablations --config=experiments/configs/ablations.py:tiny --config.variants=base,no_counts \
    --config.root=/tmp/abl                                                           # CPU smoke
  python -m experiments.ablations --config=experiments/configs/ablations.py:gpu --config.variants=base,fall_labels \
    --config.pipeline.collect.num_envs=2048 --config.nav.envs=1024 --config.nav.terrain=nav_test \
    --config.nav.risk_weight=20

``--config.pipeline.<key>`` sets a main-job key for every variant; ``--config.nav.<key>`` a
navigate key (one risk weight, threshold and hysteresis; the classifier, collection settings
and resume folders are each variant's own).

Variants (``--config.variants``, comma-separated; ``base`` is the preset itself):
  voxel, small_memory, voxel_small_memory   point memory: voxel pruning / a quarter of the capacity
  large_memory                              four times the capacity (65,536 points)
  edge_frame                                edge-aligned patches (the default: as base)
  world_frame                               the paper's world-aligned patches (dihedral augmentation)
  paper_input                               the paper's input encoding (no mask, unseen at the base's height)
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
                                            through config.nav.cost_offset / cost_scale (unset: the checkpoint's)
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
  lidar_only                                the lidar alone (the depth cameras off)
  cameras                                   the four depth cameras alone (perception.cameras) instead
                                            of the lidar
  lidar_cameras                             the lidar and the depth cameras, into one point memory
                                            (the preset's own sensors)
Variants combine with ``+`` (``pits_pitch20+voxel+edge_frame``: every part's switches; two parts
that set one key to different values are an error). Variants that change only training (no_counts,
counts_cnn, the regressions, fall_labels, privileged) reuse ``base``'s dataset (a symbolic link), and a combination reuses
the dataset of its other parts (``voxel+no_counts`` trains on ``voxel``'s), so that variant runs
first whenever one of them is asked for. Every variant's
folder resumes like the main job (finished chunks are kept), and a finished variant is not
re-run; asked for more models (``--config.pipeline.models=...``) it trains only the new ones; any other change
to a finished variant's settings is an error naming it. Navigation writes
``<variant>/nav_<model>.json`` (resume folder ``nav_<model>/``); the naive planner's results are
shared between a variant's models. Writes ``<root>/ablations.json`` and ``<root>/ablations.md``.
"""

from experiments.common import config_main, define_config, run_app
from superedge_studies import ablations

_CONFIG = define_config("experiments/configs/ablations.py")
main = config_main(_CONFIG, "ablations", ablations.run_ablations, ablations.table)

if __name__ == "__main__":
  run_app(main)
