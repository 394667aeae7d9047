"""Evaluate the trained classifiers (and the variance baseline) on the held-out test data;
writes metrics.json and figures under the workdir.

  python -m experiments.evaluate --config.workdir=runs/clf

or evaluate a finished study run folder again with this version's evaluation (new groupings and
figures), rewriting its metrics.json files and report.md:

  python -m experiments.evaluate --config.run=runs/study

or score a finished run's classifiers on another labelled dataset, e.g. the edges a SuperEdge
planner's own robots planned and walked (``experiments.navigate --config.examples_dir``), leaving the
run as it is:

  python -m experiments.evaluate --config.run=runs/study --config.on=runs/nav_examples/superedge \
      --config.out=runs/on_superedge

The keys: ``experiments/configs/evaluate.py`` (the classifier config and run, on, out, study).
"""

import sys

from absl import logging

from experiments.common import define_config, run_app
from superedge_jax.classifier.study import evaluate_classifiers
from superedge_jax.pipeline.study import evaluate_on, reevaluate

_CONFIG = define_config("experiments/configs/evaluate.py")


def main(argv):
  del argv
  logging.set_verbosity(logging.WARNING)  # orbax logs every checkpoint step at INFO
  c = _CONFIG.value
  if bool(c.on) != bool(c.out) or (c.on and not c.run):
    sys.exit(
        f"evaluate: error: config.on ({c.on!r}) and config.out ({c.out!r}) go together, with config.run "
        f"({c.run!r})"
    )
  if c.on:
    evaluate_on(c.run, c.on, c.out, c.study)
    print(f"metrics and figures of {c.run}'s classifiers on {c.on} written under {c.out}")
  elif c.run:
    reevaluate(c.run)
    print(f"metrics.json and report.md of {c.run} rewritten")
  else:
    evaluate_classifiers(c, c.workdir)
    print(f"metrics and figures written under {c.workdir}")


if __name__ == "__main__":
  run_app(main)
