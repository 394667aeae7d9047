"""Config of experiments/evaluate.py: the classifier config (``experiments/configs/classifier.py``:
evaluate its ``workdir``'s classifiers on its test data) and four keys that evaluate a finished
run instead: ``run`` (a finished main-job run folder, evaluated again with this version's
evaluation; the classifier keys are then unused), ``on`` (with ``run``: a labelled dataset
folder to score the run's classifiers on, leaving the run as it is), ``out`` (with ``on``: where
that evaluation goes) and ``study`` (with ``on``: the run's study whose classifiers are scored)."""
import importlib.util
from pathlib import Path

_spec = importlib.util.spec_from_file_location("_classifier_config", Path(__file__).with_name("classifier.py"))
_classifier = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_classifier)


def get_config():
  c = _classifier.get_config()
  c.run = ""
  c.on = ""
  c.out = ""
  c.study = "all"
  return c
