"""Evaluate the trained classifiers (and the variance baseline) on the held-out test data;
writes metrics.json and figures under the workdir.

  python -m experiments.evaluate --config=experiments/configs/classifier.py --config.workdir=runs/clf
"""
from absl import app, logging
from ml_collections import config_flags

from superedge_jax.classifier_study import evaluate_classifiers

_CONFIG = config_flags.DEFINE_config_file("config", "experiments/configs/classifier.py", lock_config=True)


def main(argv):
  del argv
  logging.set_verbosity(logging.WARNING)  # orbax logs every checkpoint step at INFO
  cfg = _CONFIG.value
  evaluate_classifiers(cfg, cfg.workdir)
  print(f"metrics and figures written under {cfg.workdir}")


if __name__ == "__main__":
  app.run(main)
