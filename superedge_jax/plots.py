"""Figures: ROC / PR overlays (the paper's Figure 5), variance histograms (Figure 6), a
height-field gallery (Figure 4), AUC versus look-ahead index, and the navigation comparison."""
from __future__ import annotations

from typing import Dict

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from superedge_jax import metrics as MT  # noqa: E402


def roc_pr_figure(labels, scores: Dict[str, np.ndarray], path):
  fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4.5))
  pos = float(np.mean(labels))
  for name, s in scores.items():
    r = MT.roc_curve(labels, s)
    v = np.asarray(r.valid)
    auc = float(MT.roc_auc(labels, s))
    a.plot(np.asarray(r.x)[v], np.asarray(r.y)[v], label=f"{name} (AUC {auc:.3f})")
    p = MT.precision_recall_curve(labels, s)
    v = np.asarray(p.valid)
    ap = float(MT.average_precision(labels, s))
    b.step(np.asarray(p.x)[v], np.asarray(p.y)[v], where="post", label=f"{name} (AP {ap:.3f})")
  a.plot([0, 1], [0, 1], "k--", lw=0.8, label="naive (AUC 0.5)")
  b.axhline(pos, color="k", ls="--", lw=0.8, label=f"naive (AP {pos:.3f})")
  a.set_xlabel("false positive rate"); a.set_ylabel("true positive rate"); a.set_title("ROC")
  b.set_xlabel("recall"); b.set_ylabel("precision"); b.set_title("Precision-recall")
  for ax in (a, b):
    ax.legend(fontsize=7); ax.grid(alpha=0.3)
  fig.tight_layout(); fig.savefig(path, dpi=120); plt.close(fig)


def variance_histogram(labels, variance, path):
  y = np.asarray(labels) > 0.5
  v = np.asarray(variance)
  fig, ax = plt.subplots(figsize=(5.5, 4))
  bins = np.linspace(0, np.quantile(v, 0.99) + 1e-9, 40)
  ax.hist(v[~y], bins=bins, alpha=0.6, density=True, label="traversable (0)")
  ax.hist(v[y], bins=bins, alpha=0.6, density=True, label="untraversable (1)")
  ax.set_xlabel("height variance of observed cells (m^2)"); ax.set_ylabel("density")
  ax.legend(); fig.tight_layout(); fig.savefig(path, dpi=120); plt.close(fig)


def gallery(batch, path, n=9, seed=0):
  rng = np.random.default_rng(seed)
  idx = rng.choice(len(batch.label), size=min(n, len(batch.label)), replace=False)
  fig, axes = plt.subplots(3, 3, figsize=(7.5, 7.5))
  for ax, i in zip(axes.flat, idx):
    h = np.asarray(batch.heights[i], np.float64)
    seen = np.asarray(batch.counts[i]) > 0
    im = ax.imshow(np.where(seen, h, np.nan), origin="lower", cmap="viridis")
    ax.set_title(f"label {int(batch.label[i])}, look-ahead {int(batch.lookahead[i])}", fontsize=8)
    ax.set_xticks([]); ax.set_yticks([])
    fig.colorbar(im, ax=ax, fraction=0.046).ax.tick_params(labelsize=6)
  fig.suptitle("edge height fields (blank: unobserved)")
  fig.tight_layout(); fig.savefig(path, dpi=110); plt.close(fig)


def auc_vs_lookahead(results: Dict[str, Dict], path):
  fig, ax = plt.subplots(figsize=(5.5, 4))
  for name, r in results.items():
    ks = sorted(r["by_lookahead"], key=int)
    auc = [r["by_lookahead"][k].get("auc", np.nan) for k in ks]
    ks = [int(k) for k in ks]
    ax.plot(ks, auc, marker="o", label=name)
  ax.axhline(0.5, color="k", ls="--", lw=0.8)
  ax.set_xlabel("look-ahead index (0 = current edge)"); ax.set_ylabel("ROC AUC")
  ax.legend(fontsize=7); ax.grid(alpha=0.3)
  fig.tight_layout(); fig.savefig(path, dpi=120); plt.close(fig)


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
  ax.set_xlabel("robot-to-edge distance at plan time"); ax.set_ylabel("ROC AUC")
  ax.legend(fontsize=7); ax.grid(alpha=0.3)
  fig.tight_layout(); fig.savefig(path, dpi=120); plt.close(fig)


def navigation_figure(rows: Dict[str, Dict], path, title: str = ""):
  """The planners of one navigation run side by side (``rows``: navigate's summaries): how
  the rollouts ended (success and falls with Wilson 95% intervals), time to goal and path
  length of the successful ones, and the edges judged per replan against the graph's."""
  from superedge_jax.nav_stats import wilson_interval
  names = list(rows)
  x = np.arange(len(names))
  fig, (a, b, c) = plt.subplots(1, 3, figsize=(13, 4.2))
  kinds = (("success_rate", "goal", "tab:green"), ("fall_rate", "fell", "tab:red"),
           ("stuck_rate", "stuck", "tab:orange"), ("timeout_or_running_rate", "timeout", "tab:gray"))
  w = 0.2
  for i, (key, label, color) in enumerate(kinds):
    rate = np.array([rows[n][key] for n in names])
    err = None
    if key in ("success_rate", "fall_rate"):
      lo_hi = [wilson_interval(int(round(rows[n][key] * rows[n]["rollouts"])), rows[n]["rollouts"]) for n in names]
      err = np.abs(np.array(lo_hi).T - rate)
    a.bar(x + (i - 1.5) * w, rate, w, yerr=err, capsize=3, color=color, label=label)
  a.set_xticks(x, names, rotation=15, fontsize=8); a.set_ylabel("share of rollouts"); a.set_ylim(0, 1)
  a.legend(fontsize=8); a.set_title("outcomes (95% intervals)")
  val = lambda n, k: np.nan if rows[n].get(k) is None else rows[n][k]
  b.bar(x - 0.2, [val(n, "time_to_goal_s") for n in names], 0.4, label="time to goal (s)")
  b.bar(x + 0.2, [val(n, "path_length_m") for n in names], 0.4, label="path length (m)")
  b.set_xticks(x, names, rotation=15, fontsize=8); b.legend(fontsize=8); b.set_title("successful rollouts")
  c.bar(x, [rows[n]["evaluations_per_replan"] for n in names], 0.5, label="edges judged per replan")
  c.axhline(rows[names[0]]["graph_edges"], color="k", ls="--", lw=0.8, label="graph edges")
  c.set_yscale("symlog", linthresh=1.0); c.set_xticks(x, names, rotation=15, fontsize=8)
  c.legend(fontsize=8); c.set_title("lazy evaluation")
  if title:
    fig.suptitle(title)
  fig.tight_layout(); fig.savefig(path, dpi=110); plt.close(fig)
