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


def gallery(batch, path, n=9, seed=0):
  rng = np.random.default_rng(seed)
  idx = rng.choice(len(batch.label), size=min(n, len(batch.label)), replace=False)
  fig, axes = plt.subplots(3, 3, figsize=(7.5, 7.5))
  for ax, i in zip(axes.flat, idx):
    h = np.asarray(batch.heights[i], np.float64)
    seen = np.asarray(batch.counts[i]) > 0
    im = ax.imshow(np.where(seen, h, np.nan), origin="lower", cmap="viridis")
    ax.set_title(f"label {int(batch.label[i])}, look-ahead {int(batch.lookahead[i])}", fontsize=8)
    ax.set_xticks([])
    ax.set_yticks([])
    fig.colorbar(im, ax=ax, fraction=0.046).ax.tick_params(labelsize=6)
  fig.suptitle("edge height fields (blank: unobserved)")
  fig.tight_layout()
  fig.savefig(path, dpi=110)
  plt.close(fig)


def auc_vs_lookahead(results: Dict[str, Dict], path):
  fig, ax = plt.subplots(figsize=(5.5, 4))
  for name, r in results.items():
    ks = sorted(r["by_lookahead"], key=int)
    auc = [r["by_lookahead"][k].get("auc", np.nan) for k in ks]
    ks = [int(k) for k in ks]
    ax.plot(ks, auc, marker="o", label=name)
  ax.axhline(0.5, color="k", ls="--", lw=0.8)
  ax.set_xlabel("look-ahead index (0 = current edge)")
  ax.set_ylabel("ROC AUC")
  ax.legend(fontsize=7)
  ax.grid(alpha=0.3)
  fig.tight_layout()
  fig.savefig(path, dpi=120)
  plt.close(fig)


def auc_vs_distance(results: Dict[str, Dict], path):
  """ROC AUC of each model per distance bin (``grouped_metrics``' ``by_distance``); a bin
  with one class only is left out of its line."""
  fig, ax = plt.subplots(figsize=(5.5, 4))
  for name, r in results.items():
    bins = list(r["by_distance"])
    auc = [r["by_distance"][b].get("auc", np.nan) for b in bins]
    ax.plot(np.arange(len(bins)), auc, marker="o", label=name)
  ax.set_xticks(np.arange(len(bins)), [f"{b} m" for b in bins], fontsize=7)
  ax.axhline(0.5, color="k", ls="--", lw=0.8)
  ax.set_xlabel("robot-to-edge distance at plan time")
  ax.set_ylabel("ROC AUC")
  ax.legend(fontsize=7)
  ax.grid(alpha=0.3)
  fig.tight_layout()
  fig.savefig(path, dpi=120)
  plt.close(fig)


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
