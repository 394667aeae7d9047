"""Classifier training throughput (examples/s, warm epochs) for every model on synthetic data.

python -m benchmarks.bench_classifier --config.n=20000 --config.epochs=3 --config.out=bench_classifier.json
"""

import jax
import ml_collections

from experiments.common import print_device, run_config_app, save_results
from superedge_jax.classifier import models
from superedge_jax.data import synthetic
from superedge_jax.classifier import train


def get_config() -> ml_collections.ConfigDict:
  """The benchmark's settings: ``--config.<key>=<value>``."""
  return ml_collections.ConfigDict(
      {
          "n": 20000,
          "epochs": 3,
          "batch_size": 256,
          "models": ",".join(models.MODELS),
          "out": "",  # JSON file for the rows
      }
  )


def main(args):
  info = print_device()
  data = synthetic.make_synthetic(jax.random.key(0), args.n)
  rows = []
  for m in args.models.split(","):
    r = train.fit(
        train.TrainConfig(
            model=m, epochs=args.epochs, batch_size=args.batch_size, patience=args.epochs
        ),
        data,
    )
    rows.append(
        {
            "model": m,
            "examples_per_s": r.examples_per_s,
            "params": r.num_params,
            "batch_size": args.batch_size,
            "train_examples": int(args.n * 0.8),
        }
    )
    print(f"{m:9s} params={r.num_params:8d}  {r.examples_per_s:12,.0f} examples/s", flush=True)
  save_results(args.out, info, rows)


if __name__ == "__main__":
  run_config_app(get_config(), main)
