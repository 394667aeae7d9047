"""Statistics of paired navigation outcomes (NumPy, host side).

The navigation study drives both planners from the same terrains, starts and goals, so its
outcomes come in pairs (one per env): a rate's uncertainty is a binomial interval, and the
comparison of two planners is a paired one (McNemar's test on the discordant pairs, and a
bootstrap over envs for the ratio of two rates).
"""

from __future__ import annotations

import math

import numpy as np


def wilson_interval(k: int, n: int, z: float = 1.959964) -> tuple:
  """Wilson score interval of a binomial proportion ``k / n`` (95% for the default ``z``)."""
  if n <= 0 or not 0 <= k <= n:
    raise ValueError(f"wilson_interval needs 0 <= k <= n and n > 0, got k={k}, n={n}")
  p = k / n
  den = 1 + z * z / n
  mid = (p + z * z / (2 * n)) / den
  half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
  return max(0.0, mid - half), min(1.0, mid + half)


def mcnemar_exact(a, b) -> dict:
  """Exact two-sided McNemar test of paired booleans ``a``, ``b`` (one pair per env): under
  the null, each discordant pair is ``a`` only or ``b`` only with probability 1/2."""
  a, b = _pairs(a, b)
  only_a, only_b = int((a & ~b).sum()), int((~a & b).sum())
  d = only_a + only_b
  tail = sum(math.comb(d, i) for i in range(min(only_a, only_b) + 1)) / 2.0**d if d else 1.0
  return {"only_first": only_a, "only_second": only_b, "p_value": min(1.0, 2 * tail)}


def paired_bootstrap_ratio(a, b, seed: int = 0, n_boot: int = 10000, level: float = 0.95) -> dict:
  """Ratio ``mean(b) / mean(a)`` of two paired boolean (or 0/1) outcomes and its percentile
  bootstrap interval, resampling envs (pairs) with replacement; resamples where ``mean(a)``
  is 0 have no ratio and are left out (their count is returned)."""
  a, b = _pairs(a, b)
  if n_boot < 1 or not 0 < level < 1:
    raise ValueError(
        f"paired_bootstrap_ratio needs n_boot >= 1 and 0 < level < 1, got {n_boot}, {level}"
    )
  a, b = a.astype(np.float64), b.astype(np.float64)
  idx = np.random.default_rng(seed).integers(0, a.size, size=(n_boot, a.size))
  ma, mb = a[idx].mean(1), b[idx].mean(1)
  ok = ma > 0
  ratio = float(b.mean() / a.mean()) if a.mean() > 0 else None
  if not ok.any():
    return {"ratio": ratio, "low": None, "high": None, "undefined_resamples": int(n_boot)}
  lo, hi = np.quantile(mb[ok] / ma[ok], [(1 - level) / 2, (1 + level) / 2])
  return {
      "ratio": ratio,
      "low": float(lo),
      "high": float(hi),
      "undefined_resamples": int((~ok).sum()),
  }


def _pairs(a, b):
  a, b = np.asarray(a).astype(bool).ravel(), np.asarray(b).astype(bool).ravel()
  if a.size != b.size or a.size == 0:
    raise ValueError(
        f"paired outcomes need two non-empty arrays of one size, got {a.size} and {b.size}"
    )
  return a, b
