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
label it is scored on, stands where the leave-one-out frequency stands).
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from superedge_jax.classifier import metrics as MET


def _check_frequencies(p, what="p"):
  p = np.asarray(p, np.float64)
  if p.ndim != 1 or p.size < 2:
    raise ValueError(f"{what} must be a 1-D array of at least 2 failure frequencies, got shape {p.shape}")
  if not np.all(np.isfinite(p) & (p >= 0) & (p <= 1)):
    raise ValueError(f"{what} must lie in [0, 1]; found {p[~(np.isfinite(p) & (p >= 0) & (p <= 1))][:5].tolist()}")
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
  tie = cq[ends] - cq[starts] - qs          # the group's other members
  num = jnp.sum(ps * (below + 0.5 * tie))
  den = jnp.sum(p) * jnp.sum(q) - jnp.sum(p * q)
  return num / den


def bayes_auc(p) -> float:
  """The expected AUC of the true failure probability ``p`` (n,) as the score against one
  label drawn per edge (see the module doc). ValueError if no pair of distinct edges can be
  one positive and one negative (every ``p`` 0, or every ``p`` 1)."""
  p = _check_frequencies(p)
  if np.sum(p) * np.sum(1 - p) - np.sum(p * (1 - p)) <= 0:
    raise ValueError("p: no edge pair can be one failure and one success (all frequencies are 0, or all 1)")
  return float(_bayes_auc(jnp.asarray(p, jnp.float32)))


def _two_class_replays(fails):
  """``fails`` (n, M) as float32 and the replays whose labels hold both classes (ValueError
  on a bad shape or values, or where no replay does)."""
  f = np.asarray(fails)
  if f.ndim != 2 or f.shape[1] < 2 or f.shape[0] < 2:
    raise ValueError(f"fails must be (edges >= 2, replays >= 2), got shape {f.shape}")
  if not np.all(np.isin(f, [0, 1])):
    raise ValueError("fails must be 0/1")
  f = f.astype(np.float32)
  n_pos = f.sum(0)
  ok = np.flatnonzero((n_pos > 0) & (n_pos < f.shape[0]))
  if ok.size == 0:
    raise ValueError("fails: every replay holds one class only; no AUC is defined")
  return f, ok


def loo_auc(fails) -> float:
  """Mean over replays ``m`` of the AUC of replay ``m``'s labels ``fails[:, m]`` against the
  failure frequency of the other replays; replays whose labels hold one class only are left
  out. ``fails`` (n, M) 0/1 with M >= 2."""
  f, ok = _two_class_replays(fails)
  rest = (f.sum(1, keepdims=True) - f) / (f.shape[1] - 1)
  aucs = jax.vmap(MET.roc_auc, in_axes=(1, 1))(jnp.asarray(f[:, ok]), jnp.asarray(rest[:, ok]))
  return float(jnp.mean(aucs))


def sampled_auc(fails, scores) -> float:
  """Mean over replays of the AUC of ``scores`` (n,) against each replay's labels: a
  classifier's figure on the same footing as :func:`loo_auc`."""
  f, ok = _two_class_replays(fails)
  s = np.asarray(scores, np.float32)
  if s.shape != (f.shape[0],):
    raise ValueError(f"scores must be ({f.shape[0]},), one per edge of fails, got {s.shape}")
  aucs = jax.vmap(MET.roc_auc, in_axes=(1, None))(jnp.asarray(f[:, ok]), jnp.asarray(s))
  return float(jnp.mean(aucs))


def bound_summary(fails, lookahead=None) -> dict:
  """``{"edges", "replays", "failure_rate", "edges_ever_failed", "bayes_auc", "loo_auc",
  "by_lookahead": {k: {...}}}``; a group whose AUC is undefined gets None."""
  f = np.asarray(fails)

  def one(sel):
    g = f[sel]
    p = g.mean(1) if g.size else np.zeros(0)
    out = {"edges": int(g.shape[0]), "failure_rate": float(p.mean()) if p.size else None,
           "edges_ever_failed": int(np.sum(p > 0))}
    for name, fn, arg in (("bayes_auc", bayes_auc, p), ("loo_auc", loo_auc, g)):
      try:
        out[name] = fn(arg)
      except ValueError:
        out[name] = None
    return out

  res = {"replays": int(f.shape[1]) if f.ndim == 2 else 0, **one(np.ones(f.shape[0], bool))}
  if lookahead is not None:
    la = np.asarray(lookahead)
    res["by_lookahead"] = {int(k): one(la == k) for k in np.unique(la)}
  return res
