"""Default config for experiments/train_classifier.py and experiments/evaluate.py.

Override on the command line, e.g. ``--config.train.epochs=5 --config.data.n_train=2000``.
"""
import ml_collections


def get_config():
  c = ml_collections.ConfigDict()
  c.workdir = "runs/classifier"
  c.data = ml_collections.ConfigDict({
      "source": "synthetic",    # "synthetic" or "dataset"
      "train_path": "",         # dataset folders (source = "dataset")
      "test_path": "",
      "n_train": 6000,          # synthetic sizes
      "n_test": 2000,
      "grid": 16,
      "max_lookahead": 4,
      "seed": 0,
  })
  c.models = "cnn,one_conv,mlp,linear,rescnn"
  c.train = ml_collections.ConfigDict({
      "epochs": 15, "batch_size": 128, "devices": 0, "learning_rate": 2e-3, "weight_decay": 1e-4,
      "loss": "bce", "pos_weight": "balanced", "patience": 5, "val_fraction": 0.2, "seed": 0,
      "label": "failure",       # dataset source: "failure" (fell or stuck, as collected), "fall" (falls only) or "blame"
      "target": "cost",         # loss "mse" learns: "cost" (failure cost), "energy" (J/m) or "tracking" (m/s)
      "heights": "observed",    # dataset source: "observed" (the point memory) or "true" (the terrain itself)
      "val_split": "rollout",   # validation split: "rollout" (each rollout's edges on one side) or "example"
  })
  c.spec = ml_collections.ConfigDict({
      "height_scale": 0.3, "use_counts": True, "count_scale": 8.0, "distance_scale": 5.0,
      "cost_scale": 10000.0,
  })
  return c
