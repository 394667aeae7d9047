"""Compare classifier settings on the validation split (never on test), over training seeds.

  python -m experiments.select_classifier --config=experiments/configs/selection.py \
      --config.data.source=dataset --config.data.train_path=runs/x/dataset/train --config.data.test_path=... \
      --config.variants="base;paper:spec.encoding=paper,spec.stats=false;mirror:train.augment=mirror" --config.out=runs/select.json
Re-running the same command resumes: the rows already in config.out are kept.
"""

from absl import logging

from experiments.common import define_config, run_app
from superedge_jax.classifier.selection import compare_variants, parse_variants

_CONFIG = define_config("experiments/configs/selection.py")


def main(argv):
  del argv
  logging.set_verbosity(logging.WARNING)
  c = _CONFIG.value
  try:
    res = compare_variants(c, parse_variants(c.variants), c.out)
  except (ValueError, FileNotFoundError) as e:
    raise SystemExit(f"select_classifier: error: {e}") from None
  for name, s in res["summary"].items():
    print(f"{name:24s} validation AUC {s['mean']:.3f} +- {s['std']:.3f} ({s['seeds']} seeds)")
  print(f"best on validation: {res['best']}")


if __name__ == "__main__":
  run_app(main)
