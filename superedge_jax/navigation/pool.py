"""Navigation runs of several seeds pooled, and two planners compared on the paired rollouts.

``run_dirs``: the resume folders of navigation runs (:mod:`superedge_jax.navigation.study`)
that differ only in ``seed`` (and ``envs``, ``env_chunks``); each holds every planner's
per-env records (``<planner>.<env chunk>.json``). The baseline's and the planner's rollout 0
of one env share terrain, start and goal, so the two are compared as pairs: the pooled
summary of each, Wilson 95% intervals of the success and fall rates, the planner-to-baseline
ratio of both rates with a paired bootstrap 95% interval over envs, exact McNemar p-values of
the fall and success pairs, and time to goal and walked length over the rollouts both
finished. ``baseline_runs`` takes the baseline's records from other folders, one per run
folder and in the same order (the same seeds and settings but SuperEdge's own knobs): it
pairs, say, two classifiers' SuperEdge runs. Where the two planners have one name, the
baseline's summary is keyed ``<name> (baseline)``.
"""

from __future__ import annotations

import json
from pathlib import Path

import ml_collections
import numpy as np

from superedge_jax.navigation import records
from superedge_jax.navigation import stats
from superedge_jax.navigation.study import SUPEREDGE_KEYS
from superedge_jax.rollout import collect


def load_records(run_dir, planner):
  """The env-chunk records of one planner in one run folder, in chunk order, and their config."""
  d = Path(run_dir)
  by_chunk = {}
  for f in d.glob(
      "*.json"
  ):  # <planner>.<chunk>.json with this planner's exact name (not one that extends it)
    name, _, chunk = f.name[: -len(".json")].rpartition(".")
    if name == planner and chunk.isdigit():
      by_chunk[int(chunk)] = f
  if not by_chunk:
    raise FileNotFoundError(f"no records of planner {planner!r} in {d} (expected {planner}.0.json)")
  chunks = sorted(by_chunk)
  files = [by_chunk[c] for c in chunks]
  saved = [json.loads(f.read_text()) for f in files]
  if chunks != list(range(len(files))):
    raise ValueError(f"planner {planner!r} in {d} has env chunks {chunks}, not 0..{len(files) - 1}")
  cfgs = [s["config"] for s in saved]
  if any(c != cfgs[0] for c in cfgs):
    raise ValueError(
        f"planner {planner!r} in {d}: its env chunks were written under different configs"
    )
  n_chunks = cfgs[0].get("env_chunks", 1)
  if len(files) != n_chunks:
    raise ValueError(
        f"planner {planner!r} in {d} has {len(files)} of its {n_chunks} env chunks: the run is unfinished"
    )
  return [s["result"] for s in saved], cfgs[0]


# what may differ between pooled runs: which rollouts they sample, not how they run
_SAMPLE_KEYS = ("seed", "envs", "env_chunks")


def _setting(
    cfg,
):  # what must agree between a run's planners (everything but SuperEdge's own knobs)
  return {k: v for k, v in cfg.items() if k not in SUPEREDGE_KEYS}


def _graph_edges(run_dir, planner) -> int:
  """The graph's edge count from a planner's summary in a run folder (0 when it has none)."""
  f = Path(run_dir) / f"{planner}.json"
  return int(json.loads(f.read_text())["result"]["graph_edges"]) if f.exists() else 0


def pool(
    run_dirs, planner, baseline="naive", seed=0, n_boot=10000, baseline_runs=None, vary=()
) -> dict:
  """Pooled, paired comparison of ``planner`` against ``baseline`` over ``run_dirs`` (the
  baseline's records from ``baseline_runs``, one folder per run folder, where given).
  ``vary``: settings besides the seed and env count that may differ between the runs, e.g.
  ``("classifier",)`` to pool runs of classifiers trained with several seeds."""
  if not run_dirs:
    raise ValueError("pool needs at least one run folder")
  base_dirs = list(run_dirs) if baseline_runs is None else list(baseline_runs)
  if len(base_dirs) != len(run_dirs):
    raise ValueError(
        f"{len(base_dirs)} baseline run folders for {len(run_dirs)} run folders: give one per run, "
        f"in the same order"
    )
  if baseline == planner and all(
      Path(b).resolve() == Path(d).resolve() for b, d in zip(base_dirs, run_dirs)
  ):
    raise ValueError(
        f"baseline and planner are both {planner!r} in the same folders: give --baseline_runs"
    )
  bkey = baseline if baseline != planner else f"{baseline} (baseline)"
  recs = {bkey: [], planner: []}
  seen, ref = {}, None
  for d, bd in zip(run_dirs, base_dirs):
    base_rec, base_cfg = load_records(bd, baseline)
    plan_rec, plan_cfg = load_records(d, planner)
    where = str(d) if bd == d else f"{bd} and {d}"
    if _setting(base_cfg) != _setting(plan_cfg):
      raise ValueError(
          f"{where}: {baseline!r} and {planner!r} ran under different settings "
          f"({_setting(base_cfg)} against {_setting(plan_cfg)})"
      )
    s = base_cfg["seed"]
    if s in seen:
      raise ValueError(
          f"{d} and {seen[s]} are both seed {s}: their rollouts are the same ones, pooled twice"
      )
    seen[s] = d
    other = {k: v for k, v in plan_cfg.items() if k not in _SAMPLE_KEYS + tuple(vary)}
    if ref is None:
      ref = (d, other)
    elif other != ref[1]:
      raise ValueError(
          f"{d} differs from {ref[0]} in more than the seed and env count"
          f"{' and ' + ', '.join(vary) if vary else ''}: {other} against {ref[1]}"
      )
    recs[bkey] += base_rec
    recs[planner] += plan_rec
  out = {k: records.column(v, "outcome", np.int32) for k, v in recs.items()}
  if out[bkey].size != out[planner].size:
    raise ValueError(
        f"{baseline!r} has {out[bkey].size} rollouts and {planner!r} {out[planner].size}: not paired"
    )
  res = {
      "runs": [str(d) for d in run_dirs],
      "baseline_runs": [str(d) for d in base_dirs],
      "seeds": sorted(seen),
      "baseline": bkey,
      "planner": planner,
      "setting": ref[1],
      "summary": {},
  }
  edges = {bkey: _graph_edges(base_dirs[0], baseline), planner: _graph_edges(run_dirs[0], planner)}
  for k, v in recs.items():
    sm = records.summarize(v, edges[k])
    n = int(out[k].size)
    sm["success_interval"] = stats.wilson_interval(int((out[k] == collect.GOAL).sum()), n)
    sm["fall_interval"] = stats.wilson_interval(int((out[k] == collect.FELL).sum()), n)
    res["summary"][k] = sm
  for name, code in (("fall", collect.FELL), ("success", collect.GOAL)):
    a, b = out[bkey] == code, out[planner] == code
    res[f"{name}_ratio"] = stats.paired_bootstrap_ratio(a, b, seed=seed, n_boot=n_boot)
    res[f"{name}_mcnemar"] = stats.mcnemar_exact(a, b)
  res["paired_goal"] = records.paired_goal_stats(recs[bkey], recs[planner])  # first: the baseline
  return res


def report(res) -> list:
  """The pooled comparison as printed lines."""
  bkey, planner = res["baseline"], res["planner"]
  lines = [
      f"{len(res['runs'])} runs (seeds {res['seeds']}), {res['summary'][bkey]['rollouts']} paired rollouts"
  ]
  for k in (bkey, planner):
    s = res["summary"][k]
    (lo, hi), (flo, fhi) = s["success_interval"], s["fall_interval"]
    lines.append(
        f"{k:>16s}: success {s['success_rate']:.3f} [{lo:.3f}, {hi:.3f}]  falls {s['fall_rate']:.3f} "
        f"[{flo:.3f}, {fhi:.3f}]  stuck {s['stuck_rate']:.3f}  timeout {s['timeout_or_running_rate']:.3f}"
    )
  for name in ("fall", "success"):
    r, m = res[f"{name}_ratio"], res[f"{name}_mcnemar"]
    iv = f"[{r['low']:.2f}, {r['high']:.2f}]" if r["low"] is not None else "[undefined]"
    ratio = f"{r['ratio']:.2f}" if r["ratio"] is not None else "undefined"
    lines.append(
        f"{name} ratio {planner}/{bkey} {ratio} {iv}; McNemar: {m['only_first']} only {bkey}, "
        f"{m['only_second']} only {planner}, p = {m['p_value']:.2g}"
    )
  g = res["paired_goal"]
  for key, unit in (("time_to_goal_s", "s"), ("path_length_m", "m")):
    if g[key] is not None:
      lines.append(
          f"{key} over the {g['both_reached_goal']} rollouts both finished: {g[key]['first']:.2f} {unit} "
          f"-> {g[key]['second']:.2f} {unit} (mean difference {g[key]['difference']:+.2f})"
      )
  return lines


def get_config() -> ml_collections.ConfigDict:
  """The config of ``experiments/nav_pool.py`` (``experiments/configs/nav_pool.py``): the
  arguments of :func:`pool`, the folder lists comma-separated."""
  return ml_collections.ConfigDict(
      {
          "runs": "",  # navigate resume_dir folders, one per seed
          "planner": "superedge",  # the planner's name in those folders (e.g. superedge_w20)
          "baseline": "naive",
          "baseline_runs": "",  # folders to read the baseline from, one per runs folder ("": those)
          "vary": "",  # settings that may differ between the runs besides seed and envs, e.g. classifier
          "boot": 10000,  # bootstrap resamples
          "seed": 0,  # bootstrap seed
          "out": "",  # "" = print only
      }
  )


def pool_config(c, log=print, meta=None) -> dict:
  """:func:`pool` of a :func:`get_config` config, its :func:`report` logged, written to ``c.out``
  where set (with ``meta``, e.g. where and how it was made, first)."""
  split = lambda v: [x for x in str(v).split(",") if x]
  if not split(c.runs):
    raise ValueError(
        "config.runs: comma-separated navigation resume folders, one per seed, are required"
    )
  res = pool(
      split(c.runs),
      c.planner,
      c.baseline,
      seed=int(c.seed),
      n_boot=int(c.boot),
      baseline_runs=split(c.baseline_runs) or None,
      vary=tuple(split(c.vary)),
  )
  for line in report(res):
    log(line)
  if c.out:
    from superedge_jax.core.files import write_json

    write_json(c.out, {**(meta or {}), **res})
  return res
