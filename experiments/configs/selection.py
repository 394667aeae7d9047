"""Config for experiments/select_classifier.py and experiments/learning_curve.py: the
classifier study's config (``experiments/configs/classifier.py``) plus the variants compared
on the validation split, the learning curve's training sizes and heights, and the output.
"""

from experiments.configs.classifier import get_config as classifier_config


def get_config():
  c = classifier_config()
  c.models = "cnn"
  # "name:train.key=value,spec.key=value;..." (classifier.selection.parse_variants)
  c.variants = "base"
  c.sizes = "1000,2000,5000,10000,20000"  # learning curve: training edges (whole rollouts drawn at random)
  c.heights = "observed,true"  # learning curve: the heights sources
  c.out = "runs/selection.json"
  return c
