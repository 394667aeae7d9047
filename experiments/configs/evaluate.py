"""Config of experiments/evaluate.py: the classifier config (``experiments/configs/classifier.py``:
evaluate its ``workdir``'s classifiers on its test data) and four keys that evaluate a finished
run instead: ``run`` (a finished main-job run folder, evaluated again with this version's
evaluation; the classifier keys are then unused), ``on`` (with ``run``: a labelled dataset
folder to score the run's classifiers on, leaving the run as it is), ``out`` (with ``on``: where
that evaluation goes) and ``study`` (with ``on``: the run's study whose classifiers are scored)."""

from experiments.configs import classifier


def get_config():
  c = classifier.get_config()
  c.run = ""
  c.on = ""
  c.out = ""
  c.study = "all"
  return c
