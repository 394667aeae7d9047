"""Test AUC against training edges for a classifier and the tree baseline, with a trend.

  python -m experiments.learning_curve --config=experiments/configs/selection.py \
      --config.data.source=dataset --config.data.train_path=... --config.data.test_path=... \
      --config.sizes=1000,2000,5000,10000,20000 --config.out=runs/curve.json
Re-running the same command resumes: the rows already in config.out are kept.
"""

from absl import logging

from experiments.common import define_config, run_app
from superedge_jax.classifier.selection import learning_curve

_CONFIG = define_config("experiments/configs/selection.py")


def main(argv):
  del argv
  logging.set_verbosity(logging.WARNING)
  c = _CONFIG.value
  try:
    sizes = [int(s) for s in str(c.sizes).split(",") if s.strip()]
    heights = tuple(h.strip() for h in str(c.heights).split(",") if h.strip())
    res = learning_curve(c, sizes, c.out, heights)
  except (ValueError, FileNotFoundError) as e:
    raise SystemExit(f"learning_curve: error: {e}") from None
  for k, t in res["trends"].items():
    print(
        f"{k:20s} AUC = {t['intercept']:.3f} + {t['per_decade']:.3f} log10(edges); at 200k: "
        f"{t['predict']['200000']:.3f}"
    )


if __name__ == "__main__":
  run_app(main)
