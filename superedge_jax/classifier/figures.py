"""Figures: ROC / PR overlays (the paper's Figure 5), variance histograms (Figure 6), a
height-field gallery (Figure 4), AUC versus look-ahead index and versus distance."""

from __future__ import annotations

from typing import Dict

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from superedge_jax.classifier import calibration  # noqa: E402
from superedge_jax.classifier import metrics  # noqa: E402


def roc_pr_figure(labels, scores: Dict[str, np.ndarray], path):
  fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4.5))
  pos = float(np.mean(labels))
  for name, s in scores.items():
    r = metrics.roc_curve(labels, s)
    v = np.asarray(r.valid)
    auc = float(metrics.roc_auc(labels, s))
    a.plot(np.asarray(r.x)[v], np.asarray(r.y)[v], label=f"{name} (AUC {auc:.3f})")
    p = metrics.precision_recall_curve(labels, s)
    v = np.asarray(p.valid)
    ap = float(metrics.average_precision(labels, s))
    b.step(np.asarray(p.x)[v], np.asarray(p.y)[v], where="post", label=f"{name} (AP {ap:.3f})")
  a.plot([0, 1], [0, 1], "k--", lw=0.8, label="naive (AUC 0.5)")
  b.axhline(pos, color="k", ls="--", lw=0.8, label=f"naive (AP {pos:.3f})")
  a.set_xlabel("false positive rate")
  a.set_ylabel("true positive rate")
  a.set_title("ROC")
  b.set_xlabel("recall")
  b.set_ylabel("precision")
  b.set_title("Precision-recall")
  for ax in (a, b):
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
  fig.tight_layout()
  fig.savefig(path, dpi=120)
  plt.close(fig)


def variance_histogram(labels, variance, path):
  y = np.asarray(labels) > 0.5
  v = np.asarray(variance)
  fig, ax = plt.subplots(figsize=(5.5, 4))
  bins = np.linspace(0, np.quantile(v, 0.99) + 1e-9, 40)
  ax.hist(v[~y], bins=bins, alpha=0.6, density=True, label="traversable (0)")
  ax.hist(v[y], bins=bins, alpha=0.6, density=True, label="untraversable (1)")
  ax.set_xlabel("height variance of observed cells (m^2)")
  ax.set_ylabel("density")
  ax.legend()
  fig.tight_layout()
  fig.savefig(path, dpi=120)
  plt.close(fig)


def gallery(batch, path, n=9, seed=0, p=None):
  """``n`` test edges' observed height fields, positives and negatives balanced (as far as each
  class has edges), on one colour scale in metres relative to the edge's reference height (the
  robot base at plan time), unseen cells blank; each title gives the label, the look-ahead
  and, with ``p`` (the first model's scores), the predicted probability."""
  rng = np.random.default_rng(seed)
  y = np.asarray(batch.label) > 0.5
  pos, neg = np.flatnonzero(y), np.flatnonzero(~y)
  k = min(n // 2 + n % 2, len(pos))
  pick = [
      rng.choice(pos, size=k, replace=False),
      rng.choice(neg, size=min(n - k, len(neg)), replace=False),
  ]
  idx = np.concatenate(pick).astype(int)
  fields = [
      np.where(np.asarray(batch.counts[i]) > 0, np.asarray(batch.heights[i], np.float64), np.nan)
      for i in idx
  ]
  seen = [f[np.isfinite(f)] for f in fields]
  allv = np.concatenate(seen) if any(x.size for x in seen) else np.zeros(1)
  lo, hi = np.percentile(allv, [2, 98]) if allv.size > 1 else (-0.5, 0.5)
  fig, axes = plt.subplots(3, 3, figsize=(8, 7.5))
  im = None
  for ax, i, f in zip(axes.flat, idx, fields):
    im = ax.imshow(f, origin="lower", cmap="viridis", vmin=lo, vmax=hi)
    title = f"label {int(batch.label[i])}, look-ahead {int(batch.lookahead[i])}"
    if p is not None:
      title += f", p = {float(p[i]):.2f}"
    ax.set_title(title, fontsize=8)
    ax.set_xticks([])
    ax.set_yticks([])
  for ax in list(axes.flat)[len(idx) :]:
    ax.axis("off")
  if im is not None:
    bar = fig.colorbar(im, ax=axes, fraction=0.03)
    bar.set_label("height relative to the base at plan time (m)")
  fig.suptitle("test edges' observed height fields (blank: unobserved; +x along the edge)")
  fig.savefig(path, dpi=110)
  plt.close(fig)


# a per-bin figure draws a bin's AUC only with at least this many edges and 5 of each class
MIN_BIN = 30


def _bin_auc(r, n_min=MIN_BIN):
  """A bin's AUC, or NaN where it is too small to say (fewer than ``n_min`` edges or 5 of a
  class), with its edge count."""
  n = int(r.get("n") or 0)
  pos = round(float(r.get("positive_fraction") or 0.0) * n)
  auc = r.get("auc")
  ok = n >= n_min and min(pos, n - pos) >= 5 and auc is not None
  return (float(auc) if ok else np.nan), n, ok


def _per_bin(results, key, path, xlabel, title, label_of):
  fig, ax = plt.subplots(figsize=(6, 4.2))
  bins, counts, ok_any = None, {}, {}
  for name, r in results.items():
    by = r[key]
    bins = list(by) if bins is None else bins
    vals = [_bin_auc(by[b]) if b in by else (np.nan, 0, False) for b in bins]
    ax.plot(np.arange(len(bins)), [v[0] for v in vals], marker="o", label=name)
    for b, v in zip(bins, vals):
      counts[b] = max(counts.get(b, 0), v[1])
      ok_any[b] = ok_any.get(b, False) or v[2]
  ticks = [f"{label_of(b)}\n(n={counts[b]:,})" for b in bins]
  ax.set_xticks(np.arange(len(bins)), ticks, fontsize=7)
  for t, b in zip(ax.get_xticklabels(), bins):
    if not ok_any[b]:
      t.set_color("0.6")  # too few edges: no AUC drawn
  ax.axhline(0.5, color="k", ls="--", lw=0.8)
  ax.set_xlabel(xlabel)
  ax.set_ylabel("ROC AUC (test)")
  ax.set_title(f"{title} (grey: under {MIN_BIN} edges or 5 of a class, not drawn)", fontsize=9)
  ax.legend(fontsize=7)
  ax.grid(alpha=0.3)
  fig.tight_layout()
  fig.savefig(path, dpi=120)
  plt.close(fig)


def auc_vs_lookahead(results: Dict[str, Dict], path):
  """ROC AUC of each model per look-ahead index, with each bin's edge count."""
  ordered = {
      k: {**r, "by_lookahead": dict(sorted(r["by_lookahead"].items(), key=lambda kv: int(kv[0])))}
      for k, r in results.items()
  }
  _per_bin(
      ordered,
      "by_lookahead",
      path,
      "look-ahead index (0 = the edge the robot is on)",
      "AUC by look-ahead",
      lambda b: str(int(b)),
  )


def auc_vs_distance(results: Dict[str, Dict], path):
  """ROC AUC of each model per distance bin (``grouped_metrics``' ``by_distance``), with
  each bin's edge count."""
  _per_bin(
      results,
      "by_distance",
      path,
      "robot-to-edge distance at plan time",
      "AUC by distance",
      lambda b: f"{b} m",
  )


def reliability_figure(labels, probs: Dict[str, np.ndarray], path, n_bins: int = 15):
  """Reliability diagram: per equal-width probability bin, the share of positives against the
  mean predicted probability (marker size: examples in the bin), with each model's ECE."""
  fig, ax = plt.subplots(figsize=(5, 4.5))
  for name, p in probs.items():
    r = calibration.reliability(labels, p, n_bins)
    cnt = np.asarray(r.count)
    m = cnt > 0
    ece = float(calibration.expected_calibration_error(labels, p, n_bins))
    ax.plot(
        np.asarray(r.confidence)[m],
        np.asarray(r.frequency)[m],
        "-o",
        ms=3,
        label=f"{name} (ECE {ece:.3f})",
    )
  ax.plot([0, 1], [0, 1], "k--", lw=0.8, label="perfectly calibrated")
  ax.set_xlabel("predicted probability")
  ax.set_ylabel("share of failures")
  ax.set_xlim(0, 1)
  ax.set_ylim(0, 1)
  ax.set_title("Reliability (test set)")
  ax.legend(fontsize=7)
  ax.grid(alpha=0.3)
  fig.tight_layout()
  fig.savefig(path, dpi=120)
  plt.close(fig)


def training_curves(rows, path):
  """Training and validation loss per epoch of each model (a panel each) and seed, the best
  epoch (the checkpoint kept) marked."""
  models = list(dict.fromkeys(r["model"] for r in rows))
  fig, axes = plt.subplots(
      1, max(len(models), 1), figsize=(4.2 * max(len(models), 1), 3.6), squeeze=False
  )
  for ax, m in zip(axes[0], models):
    mine = [r for r in rows if r["model"] == m]
    for i, seed in enumerate(dict.fromkeys(r["seed"] for r in mine)):
      rs = [r for r in mine if r["seed"] == seed]
      ep = [r["epoch"] for r in rs]
      c = f"C{i}"
      ax.plot(ep, [r["train_loss"] for r in rs], color=c, ls="--", lw=1, label=f"seed {seed} train")
      ax.plot(ep, [r["val_loss"] for r in rs], color=c, lw=1.5, label=f"seed {seed} validation")
      best = [r for r in rs if r["best"]]
      if best:
        ax.plot(best[0]["epoch"], best[0]["val_loss"], "o", color=c)
    ax.set_title(f"{m} (dot: the epoch kept)", fontsize=9)
    ax.set_xlabel("epoch")
    ax.set_ylabel("loss")
    ax.xaxis.get_major_locator().set_params(integer=True)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=6)
  fig.tight_layout()
  fig.savefig(path, dpi=110)
  plt.close(fig)
