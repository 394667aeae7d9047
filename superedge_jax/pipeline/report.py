"""``report.md`` of a study run folder, from its ``metrics.json`` content."""

from __future__ import annotations

import json
from pathlib import Path

from superedge_jax.classifier import shipped


def _fmt(x, nd=3):
  return "-" if x is None else (f"{x:.{nd}f}" if isinstance(x, float) else str(x))


def _dataset_section(name, s, rollouts):
  lines = [
      f"### {name}: {s['examples']} examples in {s['chunks']} chunks, positive fraction "
      f"{_fmt(s['positive_fraction'])}",
      "",
      "rollout outcomes: " + ", ".join(f"{k} {v}" for k, v in rollouts.items() if v),
      "",
      "| look-ahead index | examples | positive fraction |",
      "| ---: | ---: | ---: |",
  ]
  lines += [
      f"| {k} | {v['count']} | {_fmt(v['positive_fraction'])} |"
      for k, v in s["by_lookahead"].items()
  ]
  if "by_family" in s:
    lines += ["", "| terrain family | examples | positive fraction |", "| --- | ---: | ---: |"]
    lines += [
        f"| {k} | {v['count']} | {_fmt(v['positive_fraction'])} |"
        for k, v in s["by_family"].items()
    ]
  if "by_outcome" in s:
    lines += [
        "",
        "| how the example's rollout ended | examples | positive fraction |",
        "| --- | ---: | ---: |",
    ]
    lines += [
        f"| {k} | {v['count']} | {_fmt(v['positive_fraction'])} |"
        for k, v in s["by_outcome"].items()
    ]
  return lines + [""]


def _ci(v, key):
  ci = v.get(f"{key}_ci")
  return f" [{_fmt(ci[0])}, {_fmt(ci[1])}]" if ci and ci[0] is not None else ""


def _seeds(v, key):
  sd = v.get(f"{key}_seeds")
  if not sd or sd["seeds"] < 2:
    return "one seed"
  return f"{sd['mean']:.3f} +- {sd['std']:.3f} ({sd['seeds']})"


def _study_section(name, r):
  lines = [
      f"### Study `{name}`: {r['n_test']} test examples, positive fraction {_fmt(r['positive_fraction'])}",
      "",
      f"AUC and AP of the first training seed with 95% bootstrap intervals over the "
      f"{r.get('test_rollouts', '?')} test rollouts (whole rollouts resampled); mean +- standard deviation "
      f"over the training seeds (their number in brackets). Baselines: "
      f"{', '.join(r.get('baselines', ['variance']))} (see `classifier.baselines`).",
      "",
      "| model | AUC [95% CI] | AUC over seeds | AP [95% CI] | AP over seeds | accuracy | precision | recall "
      "| ECE (before calibration) |",
      "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
      f"| naive (constant) | 0.500 | - | {_fmt(r['naive_ap'])} | - | - | - | - | - |",
  ]
  for m, v in r["models"].items():
    ece = f"{_fmt(v['ece'])} ({_fmt(v['ece_raw'])})" if "ece" in v else "-"
    kind = (
        " (shipped, trained on another run's data)"
        if m.startswith("shipped_")
        else ""
        if m in r.get("learned", r["models"])
        else " (baseline)"
    )
    lines.append(
        f"| {m}{kind} | {_fmt(v['auc'])}{_ci(v, 'auc')} | {_seeds(v, 'auc')} | {_fmt(v['ap'])}{_ci(v, 'ap')} "
        f"| {_seeds(v, 'ap')} | {_fmt(v['accuracy'])} | {_fmt(v['precision'])} | {_fmt(v['recall'])} | {ece} |"
    )
  fig = f"studies/{name}/figures"
  if any("ece" in v for v in r["models"].values()):
    lines += [
        "",
        "Calibration: expected calibration error over 15 equal-width bins of the probability the "
        "planner reads (Platt scaling fitted on the validation split where it lowered the error there):",
        "",
        f"![reliability]({fig}/reliability.png)",
    ]
  lines += [
      "",
      f"![ROC and PR curves]({fig}/roc_pr.png)",
      "",
      "Look-ahead analysis (how well far, partly observed edges are judged):",
      "",
      f"![AUC against look-ahead index]({fig}/auc_vs_lookahead.png)",
      "",
  ]
  if "by_distance" in r:  # metrics.json of runs before the distance breakdown have none
    per = r["by_distance"]
    first = next(iter(per.values()))
    bins = list(first)
    lines += [
        "AUC by robot-to-edge distance at plan time:",
        "",
        "| model | " + " | ".join(f"{b} m" for b in bins) + " |",
        "| --- |" + " ---: |" * len(bins),
        "| test examples | " + " | ".join(str(first[b]["n"]) for b in bins) + " |",
    ]
    lines += [
        f"| {m} | " + " | ".join(_fmt(v[b]["auc"]) for b in bins) + " |" for m, v in per.items()
    ]
    lines += ["", f"![AUC against distance]({fig}/auc_vs_distance.png)", ""]
  if "privileged" in r:
    lines += _ceiling_section(r)
  if "train" in r:
    lines += [
        "| model | parameters | training examples/s | training time (s) | peak host / device memory (MiB) |",
        "| --- | ---: | ---: | ---: | ---: |",
    ]
    mib = lambda x: "-" if x is None else f"{x:,.0f}"
    lines += [
        f"| {m} | {v['num_params']} | {v['examples_per_s']:,.0f} | {v['train_time_s']:.1f} | "
        f"{mib(v.get('peak_host_mib'))} / {mib(v.get('peak_device_mib'))} |"
        for m, v in r["train"].items()
    ]
    lines += ["", f"Training curves (`training_curves.csv`): ![curves]({fig}/training_curves.png)"]
  lines += ["", f"Examples: ![gallery]({fig}/gallery.png)", ""]
  return lines


def _ceiling_section(r):
  """Observed against privileged (the terrain's own heights) on the same test edges and labels."""
  obs, priv = r, r["privileged"]
  looks = sorted({b for v in obs.get("by_lookahead", {}).values() for b in v}, key=int)
  lines = [
      "The ceiling: the same models, edges and labels with the terrain's own heights over each edge "
      "(`ceiling=True`); observed / privileged AUC, overall and by look-ahead index:",
      "",
      "| model | overall | " + " | ".join(f"look-ahead {b}" for b in looks) + " |",
      "| --- | ---: |" + " ---: |" * len(looks),
  ]
  for m in obs["models"]:
    if m not in priv["models"]:
      continue
    cells = [
        f"{_fmt(obs['by_lookahead'].get(m, {}).get(b, {}).get('auc'))} / "
        f"{_fmt(priv['by_lookahead'].get(m, {}).get(b, {}).get('auc'))}"
        for b in looks
    ]
    lines.append(
        f"| {m} | {_fmt(obs['models'][m]['auc'])} / {_fmt(priv['models'][m]['auc'])} | "
        + " | ".join(cells)
        + " |"
    )
  return lines + [""]


def _bound_section(b: dict):
  """The label-noise bound (``superedge_studies.label_bound``) beside the look-ahead prior and the
  classifiers on the same replayed edges, per label."""
  lines = [
      "## The label-noise bound",
      "",
      f"{b['edges']} test-terrain edges (of {b['edges_planned']} planned; kept by at least two replays), each "
      f"plan replayed {b['replays']} times from its plan-time state through the rest of its rollout "
      "under the collection's loop and labelled by its rules (`experiments.label_bound`; replay 0 is "
      "the dataset's own run). The bound is the best AUC any classifier can reach against one "
      "sampled label (leave-one-out; plug-in with the replay frequency as the truth); the look-ahead "
      "prior and the classifiers are scored against the same replayed labels.",
      "",
  ]
  for label, r in b["labels"].items():
    looks = sorted(r.get("by_lookahead", {}), key=int)
    head = [
        "| | all | " + " | ".join(f"look-ahead {k}" for k in looks) + " |",
        "| --- | ---: |" + " ---: |" * len(looks),
    ]
    row = lambda name, key: (
        f"| {name} | {_fmt(r.get(key))} | "
        + " | ".join(_fmt(r["by_lookahead"][k].get(key)) for k in looks)
        + " |"
    )
    fig = (
        lambda name, v: f"| {name} | {_fmt(v.get('all'))} | "
        + " | ".join(_fmt(v.get(k)) for k in looks)
        + " |"
    )
    ag = r["agreement"]
    lines += [
        f"Label `{label}`: a replay repeats the dataset's label on {_fmt(ag['same'])} of the edges both "
        f"keep ({_fmt(ag['positive'])} of its positives, {_fmt(ag['negative'])} of its negatives).",
        "",
    ]
    lines += head + [
        row("Bayes bound, leave-one-out", "loo_auc"),
        row("Bayes bound, plug-in", "bayes_auc"),
        fig("look-ahead prior", r["lookahead_prior"]),
        row("replay failure rate", "failure_rate"),
    ]
    lines += [fig(name, v) for name, v in r.get("classifiers", {}).items()] + [""]
  return lines


def _next_step_section(run: Path, metrics: dict) -> list:
  """Which of the run's models to use, chosen on its validation split (mean validation AUC over
  the training seeds; never the test set), its checkpoint and the navigate command for it."""
  name = next(iter(metrics["studies"]), None)
  f = run / "studies" / str(name) / "train_metrics.json"
  if name is None or not f.exists():
    return []
  rows = json.loads(f.read_text())
  val = lambda v: (v.get("val_auc_seeds") or {}).get("mean", v.get("val_auc"))
  scored = {m: val(v) for m, v in rows.items() if val(v) is not None}
  if not scored:
    return []
  best = max(scored, key=scored.get)
  ck = run / "studies" / str(name) / "checkpoints" / best
  n = (rows[best].get("val_auc_seeds") or {}).get("seeds", 1)
  own = shipped.collection_of(ck) is not None
  where = (
      "which records this run's collection settings"
      if own
      else f"saved without the collection settings, which `--config.config_from={run}` gives"
  )
  cmd = f"python -m experiments.navigate --config.classifier={ck}" + (
      "" if own else f" --config.config_from={run}"
  )
  return [
      "## What to use",
      "",
      f"`{best}`: the highest validation AUC of study `{name}` ({scored[best]:.3f}, the mean over "
      f"{n} training seed(s), on the validation split of the training terrains; the test figures "
      f"above take no part in the choice). Its checkpoint, {where}: `{ck}`. Navigate with it:",
      "",
      "```bash",
      cmd,
      "```",
      "",
  ]


def write_report(run: Path, metrics: dict) -> Path:
  run = Path(run)
  hw = metrics["hardware"]
  d = metrics["dataset"]
  lines = [
      f"# SuperEdge study: preset `{metrics['preset']}`",
      "",
      f"Hardware: {hw['device']} ({hw['platform']}, {hw['devices']} device(s)), {hw['cpu_count']} CPU cores, "
      f"jax {hw['jax']}.",
      "",
      "## Datasets",
      "",
  ]
  lines += _dataset_section("train", d["train"], d["rollouts"]["train"])
  lines += _dataset_section("test (held-out terrains)", d["test"], d["rollouts"]["test"])
  what = {
      "failure": "the rollout failed on the edge (fell or got stuck)",
      "fall": "the rollout fell on the edge (falls only; stuck edges count as negatives)",
  }
  lab = metrics.get("label", "failure")
  lines += [
      "## Classifiers",
      "",
      f"Positive label (`train.label={lab}`): {what.get(lab, lab)}.",
      "",
      "AUC / AP on the test set; the naive references are a constant score "
      "(AUC 0.5, AP = positive fraction). `variance` is the height-variance baseline.",
      "",
  ]
  for name, r in metrics["studies"].items():
    lines += _study_section(name, r)
  lines += _next_step_section(run, metrics)
  bound = run / "bound" / "bound.json"
  if bound.exists():
    lines += _bound_section(json.loads(bound.read_text()))
  v = metrics["video"]
  lines += [
      "## Video",
      "",
      f"![robots of a collection chunk]({v['path']})" if v["path"] else "no video",
      "",
      f"({v['note']})",
      "",
      "## Timings",
      "",
      "Seconds of this run of the folder; `collection_chunks` sums the wall times the dataset's chunks "
      "took when they were collected (by this run or an earlier, resumed one), compile included.",
      "",
      "| stage | seconds |",
      "| --- | ---: |",
  ]
  lines += [f"| {k[:-2]} | {val:.1f} |" for k, val in metrics["timings"].items()]
  path = run / "report.md"
  path.write_text("\n".join(lines) + "\n")
  return path
