"""A grid of terrain previews (family x difficulty) as a PNG: what each family looks like."""

from __future__ import annotations

import os

import jax
import numpy as np

from superedge_jax.sim.terrain.distributions import load_distribution
from superedge_jax.sim.terrain.families import FAMILIES, generate


def preview(
    out: str, difficulties=(0.25, 0.5, 1.0), seed: int = 0, distribution: str = "train"
) -> str:
  """Every family but ``flat`` at each difficulty, on the grid of ``distribution``; written to ``out``."""
  import matplotlib

  matplotlib.use("Agg")
  import matplotlib.pyplot as plt

  dist = load_distribution(distribution)
  fams = [f for f in FAMILIES if f != "flat"]
  fig, axes = plt.subplots(
      len(difficulties),
      len(fams),
      figsize=(2.6 * len(fams), 2.6 * len(difficulties)),
      squeeze=False,
  )
  extent = [-dist.size[0], dist.size[0], -dist.size[1], dist.size[1]]
  for j, fam in enumerate(fams):
    params = (
        {"families": ["fractal", "bumps", "stairs", "periodic_bumps", "pits"]}
        if fam == "mixture"
        else None
    )
    for i, d in enumerate(difficulties):
      h = np.asarray(
          generate(fam, jax.random.key(seed + j), d, dist.shape, dist.size, dist.cell, params)
      )
      ax = axes[i, j]
      im = ax.imshow(h, origin="lower", extent=extent, cmap="terrain")
      ax.set_title(f"{fam}\ndifficulty {d:g}", fontsize=8)
      ax.set_xticks([])
      ax.set_yticks([])
      fig.colorbar(im, ax=ax, fraction=0.046, pad=0.02).ax.tick_params(labelsize=6)
  fig.tight_layout()
  os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
  fig.savefig(out, dpi=110)
  plt.close(fig)
  return out
