"""Train every edge classifier of the config on the training data.

  python -m experiments.train_classifier --config=experiments/configs/classifier.py \
      --config.train.epochs=5 --config.workdir=runs/clf
"""

from absl import logging

from experiments.common import define_config, run_app
from superedge_jax.classifier.study import train_classifiers

_CONFIG = define_config("experiments/configs/classifier.py")


def main(argv):
  del argv
  logging.set_verbosity(logging.WARNING)  # orbax logs every checkpoint step at INFO
  cfg = _CONFIG.value
  train_classifiers(cfg, cfg.workdir)


if __name__ == "__main__":
  run_app(main)
