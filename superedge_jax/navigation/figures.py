"""Figures of a navigation run: the planners' outcomes side by side."""

from __future__ import annotations

from typing import Dict

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from superedge_jax.navigation.stats import wilson_interval  # noqa: E402


def navigation_figure(rows: Dict[str, Dict], path, title: str = ""):
  """The planners of one navigation run side by side (``rows``: navigate's summaries): how
  the rollouts ended (success and falls with Wilson 95% intervals), time to goal and path
  length of the successful ones, and the edges judged per replan against the graph's."""
  names = list(rows)
  x = np.arange(len(names))
  fig, (a, b, c) = plt.subplots(1, 3, figsize=(13, 4.2))
  kinds = (
      ("success_rate", "goal", "tab:green"),
      ("fall_rate", "fell", "tab:red"),
      ("stuck_rate", "stuck", "tab:orange"),
      ("timeout_or_running_rate", "timeout", "tab:gray"),
  )
  w = 0.2
  for i, (key, label, color) in enumerate(kinds):
    rate = np.array([rows[n][key] for n in names])
    err = None
    if key in ("success_rate", "fall_rate"):
      lo_hi = [
          wilson_interval(int(round(rows[n][key] * rows[n]["rollouts"])), rows[n]["rollouts"])
          for n in names
      ]
      err = np.abs(np.array(lo_hi).T - rate)
    a.bar(x + (i - 1.5) * w, rate, w, yerr=err, capsize=3, color=color, label=label)
  a.set_xticks(x, names, rotation=15, fontsize=8)
  a.set_ylabel("share of rollouts")
  a.set_ylim(0, 1)
  a.legend(fontsize=8)
  a.set_title("outcomes (95% intervals)")
  val = lambda n, k: np.nan if rows[n].get(k) is None else rows[n][k]
  b.bar(x - 0.2, [val(n, "time_to_goal_s") for n in names], 0.4, label="time to goal (s)")
  b.bar(x + 0.2, [val(n, "path_length_m") for n in names], 0.4, label="path length (m)")
  b.set_xticks(x, names, rotation=15, fontsize=8)
  b.legend(fontsize=8)
  b.set_title("successful rollouts")
  c.bar(x, [rows[n]["evaluations_per_replan"] for n in names], 0.5, label="edges judged per replan")
  c.axhline(rows[names[0]]["graph_edges"], color="k", ls="--", lw=0.8, label="graph edges")
  c.set_yscale("symlog", linthresh=1.0)
  c.set_xticks(x, names, rotation=15, fontsize=8)
  c.legend(fontsize=8)
  c.set_title("lazy evaluation")
  if title:
    fig.suptitle(title)
  fig.tight_layout()
  fig.savefig(path, dpi=110)
  plt.close(fig)
