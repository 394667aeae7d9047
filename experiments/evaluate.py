"""Evaluate the trained classifiers (and the variance baseline) on the held-out test data;
writes metrics.json and figures under the workdir.

  python -m experiments.evaluate --config=experiments/configs/classifier.py --config.workdir=runs/clf

or evaluate a finished study run folder again with this version's evaluation (new groupings and
figures), rewriting its metrics.json files and report.md:

  python -m experiments.evaluate --run=runs/study

or score a finished run's classifiers on another labelled dataset, e.g. the edges a SuperEdge
planner's own robots planned and walked (``experiments.navigate --config.examples_dir``), leaving the
run as it is:

  python -m experiments.evaluate --run=runs/study --test_path=runs/nav_examples/superedge --out=runs/on_superedge
"""
from absl import app, flags, logging

from experiments.common import run_app
from ml_collections import config_flags

from superedge_jax.classifier.study import evaluate_classifiers

_CONFIG = config_flags.DEFINE_config_file("config", "experiments/configs/classifier.py", lock_config=True)
_RUN = flags.DEFINE_string("run", None, "a finished study run folder to evaluate again (the config is then unused)")
_TEST = flags.DEFINE_string("test_path", None, "with --run: a labelled dataset folder to score the run's classifiers on")
_OUT = flags.DEFINE_string("out", None, "with --test_path: where that evaluation's metrics.json and figures go")
_STUDY = flags.DEFINE_string("study", "all", "with --test_path: the run's study whose classifiers are scored")


def main(argv):
  del argv
  logging.set_verbosity(logging.WARNING)  # orbax logs every checkpoint step at INFO
  if (_TEST.value is None) != (_OUT.value is None) or (_TEST.value and not _RUN.value):
    raise app.UsageError(f"--test_path ({_TEST.value!r}) and --out ({_OUT.value!r}) go together, with --run "
                         f"({_RUN.value!r})")
  if _TEST.value:
    from superedge_jax.pipeline.study import evaluate_on
    evaluate_on(_RUN.value, _TEST.value, _OUT.value, _STUDY.value)
    print(f"metrics and figures of {_RUN.value}'s classifiers on {_TEST.value} written under {_OUT.value}")
    return
  if _RUN.value:
    from superedge_jax.pipeline.study import reevaluate
    reevaluate(_RUN.value)
    print(f"metrics.json and report.md of {_RUN.value} rewritten")
    return
  cfg = _CONFIG.value
  evaluate_classifiers(cfg, cfg.workdir)
  print(f"metrics and figures written under {cfg.workdir}")


if __name__ == "__main__":
  run_app(main)
