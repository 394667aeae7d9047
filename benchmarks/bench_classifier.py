"""Classifier training throughput (examples/s, warm epochs) for every model on synthetic data.

  python -m benchmarks.bench_classifier --n=20000 --epochs=3 --out=bench_classifier.json
"""
import argparse

import jax

from experiments.common import print_device, save_results
from superedge_jax.classifier import models as MD
from superedge_jax.data import synthetic as SY
from superedge_jax.classifier import train as TRN


def main(argv=None):
  ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  ap.add_argument("--n", type=int, default=20000)
  ap.add_argument("--epochs", type=int, default=3)
  ap.add_argument("--batch_size", type=int, default=256)
  ap.add_argument("--models", default=",".join(MD.MODELS))
  ap.add_argument("--out", default=None)
  args = ap.parse_args(argv)
  info = print_device()
  data = SY.make_synthetic(jax.random.key(0), args.n)
  rows = []
  for m in args.models.split(","):
    r = TRN.fit(TRN.TrainConfig(model=m, epochs=args.epochs, batch_size=args.batch_size, patience=args.epochs), data)
    rows.append({"model": m, "examples_per_s": r.examples_per_s, "params": r.num_params,
                 "batch_size": args.batch_size, "train_examples": int(args.n * 0.8)})
    print(f"{m:9s} params={r.num_params:8d}  {r.examples_per_s:12,.0f} examples/s", flush=True)
  save_results(args.out, info, rows)


if __name__ == "__main__":
  main()
