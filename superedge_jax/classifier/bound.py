"""The label-noise bound: the best ROC AUC any classifier can reach against one sampled label.

In: per edge, the outcomes of ``M`` independent replays of the same plan-time state
(``fails`` (n, M) bool, from ``superedge_jax.rollout.replay``) or their failure frequency
``p`` (n,). Out: AUC figures.

An edge fails with probability ``p_i``; a dataset holds one sampled label per edge. The
score that ranks edges best against such labels is ``p`` itself, and its expected AUC over
the labels' draws is, to first order (the ratio of the expected pair counts),

  sum_{i != j} p_i (1 - p_j) [1(p_i > p_j) + 1/2 1(p_i = p_j)] / sum_{i != j} p_i (1 - p_j)

(:func:`bayes_auc`: no classifier can rank better than the truth). With frequencies
estimated from a few replays, the plug-in value is noisy both ways; :func:`loo_auc` gives
the held-out form: the AUC of each replay's labels against the frequency of the other
``M - 1`` replays, averaged over replays (a real classifier's score, learnt without the
label it is scored on, stands where the leave-one-out frequency stands). A replay may leave
an edge unlabelled (the dataset's filters: too few samples in its corridor, a rollout that
did not end): ``kept`` (n, M) says which labels exist, and every figure uses those alone.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from superedge_jax.classifier import intervals


def _check_frequencies(p, what="p"):
  p = np.asarray(p, np.float64)
  if p.ndim != 1 or p.size < 2:
    raise ValueError(
        f"{what} must be a 1-D array of at least 2 failure frequencies, got shape {p.shape}"
    )
  if not np.all(np.isfinite(p) & (p >= 0) & (p <= 1)):
    raise ValueError(
        f"{what} must lie in [0, 1]; found {p[~(np.isfinite(p) & (p >= 0) & (p <= 1))][:5].tolist()}"
    )
  return p


@jax.jit
def _bayes_auc(p):
  q = 1.0 - p
  order = jnp.argsort(p)
  ps, qs = p[order], q[order]
  # per sorted position: the negative mass strictly below and within its tie group
  starts = jnp.searchsorted(ps, ps, side="left")
  ends = jnp.searchsorted(ps, ps, side="right")
  cq = jnp.concatenate([jnp.zeros(1, p.dtype), jnp.cumsum(qs)])
  below = cq[starts]
  tie = cq[ends] - cq[starts] - qs  # the group's other members
  num = jnp.sum(ps * (below + 0.5 * tie))
  den = jnp.sum(p) * jnp.sum(q) - jnp.sum(p * q)
  return num / den


def bayes_auc(p) -> float:
  """The expected AUC of the true failure probability ``p`` (n,) as the score against one
  label drawn per edge (see the module doc). ValueError if no pair of distinct edges can be
  one positive and one negative (every ``p`` 0, or every ``p`` 1)."""
  p = _check_frequencies(p)
  if np.sum(p) * np.sum(1 - p) - np.sum(p * (1 - p)) <= 0:
    raise ValueError(
        "p: no edge pair can be one failure and one success (all frequencies are 0, or all 1)"
    )
  return float(_bayes_auc(jnp.asarray(p, jnp.float32)))


def _replays(fails, kept):
  """``fails`` (n, M) as float64 and ``kept`` (n, M) bool (all True when None): ValueError on a
  bad shape or values."""
  f = np.asarray(fails)
  if f.ndim != 2 or f.shape[1] < 2 or f.shape[0] < 2:
    raise ValueError(f"fails must be (edges >= 2, replays >= 2), got shape {f.shape}")
  if not np.all(np.isin(f, [0, 1])):
    raise ValueError("fails must be 0/1")
  k = np.ones(f.shape, bool) if kept is None else np.asarray(kept, bool)
  if k.shape != f.shape:
    raise ValueError(f"kept must have the shape of fails {f.shape}, got {k.shape}")
  return f.astype(np.float64), k


def _mean_defined(aucs, what):
  aucs = np.asarray(aucs, np.float64)
  if not np.any(np.isfinite(aucs)):
    raise ValueError(f"{what}: every replay holds one class only; no AUC is defined")
  return float(np.nanmean(aucs))


def loo_auc(fails, kept=None) -> float:
  """Mean over replays ``m`` of the AUC of replay ``m``'s labels ``fails[:, m]`` against the
  failure frequency of the other replays; replays whose labels hold one class only are left
  out. ``fails`` (n, M) 0/1 with M >= 2. ``kept`` (n, M): where replay ``m`` labels edge ``i``
  at all (the dataset's filters); replay ``m`` is scored on the edges it keeps that another
  replay keeps too, against the frequency over those others."""
  f, k = _replays(fails, kept)
  aucs = []
  for m in range(f.shape[1]):
    others = np.delete(np.arange(f.shape[1]), m)
    n_other = k[:, others].sum(1)
    rest = (f[:, others] * k[:, others]).sum(1) / np.maximum(n_other, 1)
    aucs.append(
        intervals.weighted_auc_ap(
            f[:, m], rest, (k[:, m] & (n_other > 0))[None].astype(np.float64)
        )[0][0]
    )
  return _mean_defined(aucs, "fails")


def sampled_auc(fails, scores, kept=None) -> float:
  """Mean over replays of the AUC of ``scores`` (n,) against each replay's labels (on the
  edges it keeps): a classifier's figure on the same footing as :func:`loo_auc`."""
  f, k = _replays(fails, kept)
  s = np.asarray(scores, np.float64)
  if s.shape != (f.shape[0],):
    raise ValueError(f"scores must be ({f.shape[0]},), one per edge of fails, got {s.shape}")
  aucs = [
      intervals.weighted_auc_ap(f[:, m], s, k[:, m][None].astype(np.float64))[0][0]
      for m in range(f.shape[1])
  ]
  return _mean_defined(aucs, "fails")


def lookahead_auc(fails, lookahead, kept=None) -> float:
  """:func:`loo_auc` of a score that knows the look-ahead index alone: replay ``m``'s labels
  against the failure rate per look-ahead index over the other replays (the look-ahead prior,
  fitted without the labels it is scored on)."""
  f, k = _replays(fails, kept)
  la = np.asarray(lookahead)
  if la.shape != (f.shape[0],):
    raise ValueError(f"lookahead must be ({f.shape[0]},), one per edge of fails, got {la.shape}")
  _, idx = np.unique(la, return_inverse=True)
  aucs = []
  for m in range(f.shape[1]):
    others = np.delete(np.arange(f.shape[1]), m)
    pos = np.bincount(idx, (f[:, others] * k[:, others]).sum(1))
    cnt = np.bincount(idx, k[:, others].sum(1))
    rate = np.where(cnt > 0, pos / np.maximum(cnt, 1), 0.0)[idx]
    aucs.append(intervals.weighted_auc_ap(f[:, m], rate, k[:, m][None].astype(np.float64))[0][0])
  return _mean_defined(aucs, "fails")


def frequencies(fails, kept=None) -> np.ndarray:
  """Each edge's failure frequency over the replays that keep it (NaN where none does)."""
  f = np.asarray(fails, np.float64)
  k = np.ones(f.shape, bool) if kept is None else np.asarray(kept, bool)
  with np.errstate(invalid="ignore", divide="ignore"):
    return np.where(k.sum(1) > 0, (f * k).sum(1) / k.sum(1), np.nan)


def bound_summary(fails, lookahead=None, kept=None) -> dict:
  """``{"edges", "replays", "failure_rate", "edges_ever_failed", "bayes_auc", "loo_auc",
  "by_lookahead": {k: {...}}}``; a group whose AUC is undefined gets None. ``kept`` as in
  :func:`loo_auc` (the failure rate and the plug-in bound over the replays that keep an edge)."""
  f = np.asarray(fails)
  k = np.ones(f.shape, bool) if kept is None else np.asarray(kept, bool)

  def one(sel):
    g, gk = f[sel], k[sel]
    p = frequencies(g, gk) if g.size else np.zeros(0)
    p = p[np.isfinite(p)]
    out = {
        "edges": int(g.shape[0]),
        "failure_rate": float(p.mean()) if p.size else None,
        "edges_ever_failed": int(np.sum(p > 0)),
    }
    for name, fn, args in (("bayes_auc", bayes_auc, (p,)), ("loo_auc", loo_auc, (g, gk))):
      try:
        out[name] = fn(*args)
      except ValueError:
        out[name] = None
    return out

  res = {"replays": int(f.shape[1]) if f.ndim == 2 else 0, **one(np.ones(f.shape[0], bool))}
  if lookahead is not None:
    la = np.asarray(lookahead)
    res["by_lookahead"] = {int(j): one(la == j) for j in np.unique(la)}
  return res
