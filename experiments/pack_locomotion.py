"""Pack a locomotion workdir into one tar to move a training between machines: the newest
checkpoint only (enough to resume), the learning curve, the run log and the policy.

  python -m experiments.pack_locomotion runs/locomotion /path/to/loc.tar [--cache]
  tar xf /path/to/loc.tar          # on the other machine, from the same working directory
"""
import argparse
import tarfile
from pathlib import Path

from superedge_jax.sim.locomotion.training import latest_checkpoint


def main():
  ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  ap.add_argument("workdir")
  ap.add_argument("tar")
  ap.add_argument("--cache", default=None, help="also pack this compilation-cache folder")
  a = ap.parse_args()
  w = Path(a.workdir)
  ckpt, steps = latest_checkpoint(w / "checkpoints")
  with tarfile.open(a.tar, "w") as t:
    for name in ("learning_curve.csv", "training.json", "policy.npz"):
      if (w / name).exists():
        t.add(w / name)
    if ckpt is not None:
      t.add(ckpt)
    if a.cache and Path(a.cache).exists():
      t.add(a.cache)
  print(f"packed {w} (checkpoint at {steps} steps: {ckpt}) into {a.tar}")


if __name__ == "__main__":
  main()
