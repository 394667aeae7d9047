"""Pool navigation runs of several seeds and compare two planners on the paired rollouts
(``superedge_jax.navigation.pool``).

  python -m experiments.nav_pool --runs runs/nav_s0,runs/nav_s1,runs/nav_s2 --planner superedge
  python -m experiments.nav_pool --runs ... --planner superedge_w20 --out pooled.json
  python -m experiments.nav_pool --runs runs/counts/nav_s0,runs/counts/nav_s1 --planner superedge \
    --baseline superedge --baseline_runs runs/base/nav_s0,runs/base/nav_s1   # two classifiers

``--runs``: the ``--config.resume_dir`` folders of ``experiments.navigate`` runs that differ only in
``--seed`` (and ``--envs``, ``--env_chunks``).
"""
import argparse

from experiments.common import write_json
from superedge_jax.navigation.pool import pool


def report(res) -> list:
  """The pooled comparison as printed lines."""
  bkey, planner = res["baseline"], res["planner"]
  lines = [f"{len(res['runs'])} runs (seeds {res['seeds']}), {res['summary'][bkey]['rollouts']} paired rollouts"]
  for k in (bkey, planner):
    s = res["summary"][k]
    (lo, hi), (flo, fhi) = s["success_interval"], s["fall_interval"]
    lines.append(f"{k:>16s}: success {s['success_rate']:.3f} [{lo:.3f}, {hi:.3f}]  falls {s['fall_rate']:.3f} "
                 f"[{flo:.3f}, {fhi:.3f}]  stuck {s['stuck_rate']:.3f}  timeout {s['timeout_or_running_rate']:.3f}")
  for name in ("fall", "success"):
    r, m = res[f"{name}_ratio"], res[f"{name}_mcnemar"]
    iv = f"[{r['low']:.2f}, {r['high']:.2f}]" if r["low"] is not None else "[undefined]"
    ratio = f"{r['ratio']:.2f}" if r["ratio"] is not None else "undefined"
    lines.append(f"{name} ratio {planner}/{bkey} {ratio} {iv}; McNemar: {m['only_first']} only {bkey}, "
                 f"{m['only_second']} only {planner}, p = {m['p_value']:.2g}")
  g = res["paired_goal"]
  for key, unit in (("time_to_goal_s", "s"), ("path_length_m", "m")):
    if g[key] is not None:
      lines.append(f"{key} over the {g['both_reached_goal']} rollouts both finished: {g[key]['first']:.2f} {unit} "
                   f"-> {g[key]['second']:.2f} {unit} (mean difference {g[key]['difference']:+.2f})")
  return lines


def main(argv=None):
  ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  ap.add_argument("--runs", required=True, help="comma-separated navigate --config.resume_dir folders, one per seed")
  ap.add_argument("--planner", default="superedge", help="the planner's name in those folders (e.g. superedge_w20)")
  ap.add_argument("--baseline", default="naive")
  ap.add_argument("--baseline_runs", default=None,
                  help="comma-separated folders to read the baseline from, one per --runs folder (default: those)")
  ap.add_argument("--vary", default="", help="comma-separated settings that may differ between the runs besides "
                  "--seed and --envs, e.g. classifier (runs of classifiers trained with several seeds)")
  ap.add_argument("--boot", type=int, default=10000, help="bootstrap resamples")
  ap.add_argument("--seed", type=int, default=0, help="bootstrap seed")
  ap.add_argument("--out", default=None)
  a = ap.parse_args(argv)
  runs = [r for r in a.runs.split(",") if r]
  base_runs = None if a.baseline_runs is None else [r for r in a.baseline_runs.split(",") if r]
  res = pool(runs, a.planner, a.baseline, seed=a.seed, n_boot=a.boot, baseline_runs=base_runs,
             vary=tuple(v for v in a.vary.split(",") if v))
  print("\n".join(report(res)))
  if a.out:
    write_json(a.out, res)


if __name__ == "__main__":
  main()
