"""Evaluate the trained classifiers (and the variance baseline) on the held-out test data;
writes metrics.json and figures under the workdir.

  python -m experiments.evaluate --config=experiments/configs/classifier.py --config.workdir=runs/clf

or evaluate a finished study run folder again with this version's evaluation (new groupings and
figures), rewriting its metrics.json files and report.md:

  python -m experiments.evaluate --run=runs/study
"""
from absl import app, flags, logging
from ml_collections import config_flags

from superedge_jax.classifier_study import evaluate_classifiers

_CONFIG = config_flags.DEFINE_config_file("config", "experiments/configs/classifier.py", lock_config=True)
_RUN = flags.DEFINE_string("run", None, "a finished study run folder to evaluate again (the config is then unused)")


def main(argv):
  del argv
  logging.set_verbosity(logging.WARNING)  # orbax logs every checkpoint step at INFO
  if _RUN.value:
    from superedge_jax.study import reevaluate
    reevaluate(_RUN.value)
    print(f"metrics.json and report.md of {_RUN.value} rewritten")
    return
  cfg = _CONFIG.value
  evaluate_classifiers(cfg, cfg.workdir)
  print(f"metrics and figures written under {cfg.workdir}")


if __name__ == "__main__":
  app.run(main)
