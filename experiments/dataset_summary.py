"""Print (and save as summary.json beside it) a dataset's counts and positive fractions.

  python -m experiments.dataset_summary runs/collect/dataset
"""
import argparse
import json
from pathlib import Path

from superedge_jax.rollout.collect import OUTCOMES
from superedge_jax.data.dataset import summarize


def main(argv=None):
  ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  ap.add_argument("path")
  args = ap.parse_args(argv)
  s = summarize(args.path, OUTCOMES)
  print(f"{s['examples']} examples in {s['chunks']} chunks, positive fraction {s['positive_fraction']}")
  for name in ("by_lookahead", "by_family", "by_outcome"):
    for k, v in s.get(name, {}).items():
      print(f"  {name[3:]:9s} {k:>16s}: {v['count']:8d} examples, {v['positive_fraction']:.3f} positive")
  p = Path(args.path)
  out = (p if p.is_dir() else p.parent) / "summary.json"
  out.write_text(json.dumps(s, indent=2))
  print(f"summary written to {out}")


if __name__ == "__main__":
  main()
