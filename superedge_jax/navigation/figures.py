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
      ("timeout_or_running_rate", "still walking", "tab:gray"),
      ("no_route_rate", "no route", "tab:purple"),
  )
  w = 0.16
  for i, (key, label, color) in enumerate(kinds):
    rate = np.array([rows[n].get(key, 0.0) for n in names])
    err = None
    if key in ("success_rate", "fall_rate"):
      lo_hi = [
          wilson_interval(int(round(rows[n][key] * rows[n]["rollouts"])), rows[n]["rollouts"])
          for n in names
      ]
      err = np.abs(np.array(lo_hi).T - rate)
    a.bar(x + (i - 2) * w, rate, w, yerr=err, capsize=3, color=color, label=label)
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


# how a rollout ended (rollout.collect.OUTCOMES codes): marker and colour of its end point
_ENDS = {
    0: ("still walking", ">", "tab:gray"),
    1: ("goal", "*", "tab:green"),
    2: ("fell", "X", "tab:red"),
    3: ("stuck", "s", "tab:orange"),
    4: ("still walking", ">", "tab:gray"),
    5: ("non-finite", "x", "k"),
    6: ("no route", "D", "tab:purple"),
}
_PATH_COLOURS = ("tab:blue", "tab:pink", "tab:cyan", "tab:olive", "tab:brown")


def _paths_legend(names):
  from matplotlib.lines import Line2D

  paths = [
      Line2D([], [], color=_PATH_COLOURS[j % len(_PATH_COLOURS)], label=n)
      for j, n in enumerate(names)
  ]
  kinds = {v[0]: v for v in _ENDS.values()}  # one entry per kind of end
  ends = [Line2D([], [], ls="", marker=m, color=c, label=lab) for lab, m, c in kinds.values()]
  return paths + ends + [Line2D([], [], ls="", marker="o", mfc="none", mec="k", label="goal")]


def paths_figure(tracks: Dict[str, list], heightfields, graph, planners, path, title: str = ""):
  """Top-down, one panel per robot: its terrain's heights, the planning graph with each edge
  coloured by the p that the first SuperEdge planner held for it at the end (grey: never
  judged), every planner's path of that robot (``tracks``: {planner: records.tracks' list}),
  its goal, and where and how each path ended."""
  from matplotlib import cm, colors
  from matplotlib.collections import LineCollection

  n = len(heightfields)
  fig, axes = plt.subplots(1, n, figsize=(4.6 * n + 1.2, 4.8), squeeze=False)
  nodes, e = np.asarray(graph.nodes), np.asarray(graph.edges)
  segs = np.stack([nodes[e[:, 0]], nodes[e[:, 1]]], 1)
  judged_by = next(
      (
          p
          for p in tracks
          if p != "naive" and any(v is not None for t in tracks[p] for v in t["belief"])
      ),
      None,
  )
  norm = colors.Normalize(0.0, 1.0)
  risk_map = matplotlib.colormaps["RdYlGn_r"]
  lo = min(float(np.min(h.data)) for h in heightfields)
  hi = max(float(np.max(h.data)) for h in heightfields)
  for i, (ax, hf) in enumerate(zip(axes[0], heightfields)):
    sx, sy = hf.size
    im = ax.imshow(
        np.asarray(hf.data),
        origin="lower",
        extent=(-sx, sx, -sy, sy),
        cmap="gray",
        vmin=lo,
        vmax=hi,
    )
    belief = None
    if judged_by is not None and i < len(tracks[judged_by]):
      belief = np.array([np.nan if v is None else v for v in tracks[judged_by][i]["belief"]])
    col = (
        np.where(
            np.isfinite(belief)[:, None],
            risk_map(norm(np.nan_to_num(belief))),
            (0.6, 0.6, 0.6, 0.25),
        )
        if belief is not None
        else (0.6, 0.6, 0.6, 0.25)
    )
    ax.add_collection(LineCollection(segs, colors=col, linewidths=0.6))
    for j, (name, ts) in enumerate(tracks.items()):
      if i >= len(ts):
        continue
      t = ts[i]
      xy = np.asarray(t["xy"], float).reshape(-1, 2)
      c = _PATH_COLOURS[j % len(_PATH_COLOURS)]
      if len(xy):
        ax.plot(xy[:, 0], xy[:, 1], color=c, lw=1.6, label=name if i == 0 else None)
        label, marker, mc = _ENDS.get(t["outcome"], ("?", "o", "k"))
        ax.plot(*xy[-1], marker=marker, color=mc, ms=10, mec=c, mew=1.5)
      goal = t["goal"]
    ax.plot(*goal, marker="o", ms=12, mfc="none", mec="k", mew=2)
    ax.set_xlim(-sx, sx)
    ax.set_ylim(-sy, sy)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"robot {i}", fontsize=9)
  fig.colorbar(im, ax=axes[0, -1], fraction=0.046, label="terrain height (m, world z)")
  if judged_by is not None:
    sm = cm.ScalarMappable(norm=norm, cmap=risk_map)
    fig.colorbar(sm, ax=axes[0, 0], fraction=0.046, label=f"edge p held by {judged_by} at the end")
  handles = _paths_legend(list(tracks))
  fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8)
  if title:
    fig.suptitle(title)
  fig.tight_layout(rect=(0, 0.08, 1, 1))
  fig.savefig(path, dpi=100)
  plt.close(fig)
