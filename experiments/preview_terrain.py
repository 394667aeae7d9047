"""Renders a grid of terrain previews (family x difficulty) to a PNG.

  python experiments/preview_terrain.py --out runs/terrain_preview.png
"""
from __future__ import annotations

import argparse
import os

import jax
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from superedge_jax.sim import terrain as T  # noqa: E402


def main(argv=None):
  ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  ap.add_argument("--out", default="runs/terrain_preview.png")
  ap.add_argument("--difficulties", default="0.25,0.5,1.0")
  ap.add_argument("--seed", type=int, default=0)
  args = ap.parse_args(argv)
  dist = T.load_distribution("train")
  diffs = [float(x) for x in args.difficulties.split(",")]
  fams = [f for f in T.FAMILIES if f != "flat"]
  fig, axes = plt.subplots(len(diffs), len(fams), figsize=(2.6 * len(fams), 2.6 * len(diffs)))
  extent = [-dist.size[0], dist.size[0], -dist.size[1], dist.size[1]]
  for j, fam in enumerate(fams):
    params = {"families": ["fractal", "bumps", "stairs", "periodic_bumps", "pits"]} if fam == "mixture" else None
    for i, d in enumerate(diffs):
      h = np.asarray(T.generate(fam, jax.random.key(args.seed + j), d, dist.shape, dist.size, dist.cell, params))
      ax = axes[i, j]
      im = ax.imshow(h, origin="lower", extent=extent, cmap="terrain")
      ax.set_title(f"{fam}\ndifficulty {d:g}", fontsize=8)
      ax.set_xticks([]); ax.set_yticks([])
      fig.colorbar(im, ax=ax, fraction=0.046, pad=0.02).ax.tick_params(labelsize=6)
  fig.tight_layout()
  os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
  fig.savefig(args.out, dpi=110)
  print(f"terrain preview written to {args.out}")


if __name__ == "__main__":
  main()
