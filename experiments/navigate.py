"""Closed-loop navigation on held-out terrains: the naive planner against SuperEdge (the
trained classifier as lazy edge evaluator), same terrains, starts and goals.

  python -m experiments.navigate --classifier=runs/gpu/studies/all/checkpoints/cnn --envs=1024
  python -m experiments.navigate --classifier=... --envs=2 --replans=4 --policy=zero     # CPU smoke
  python -m experiments.navigate --classifier=... --terrain=nav_test --risk_weight=4,20   # a weight sweep
  python -m experiments.navigate --classifier=... --risk_weight=20 --block_threshold=0.5,0.1   # a threshold sweep

Reports per planner (``superedge_jax.navigation.study``): success, fall, stuck and timeout
rates, time to goal and walked length of successful rollouts, edges evaluated per replan
against the graph's edge count, and the planning time per replan of all envs (jitted, warm).
"""
import argparse
import json
from pathlib import Path

from experiments.common import enable_compile_cache, policy_from_flag, print_device
from superedge_jax.navigation import figures as nav_figures
from superedge_jax.navigation import study as NAV



def parser() -> argparse.ArgumentParser:
  ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  ap.add_argument("--classifier", required=True,
                  help="classifier checkpoint folder: a fall classifier (bce) or a cost regression (mse; see --cost_scale)")
  ap.add_argument("--policy", default="", help='locomotion policy .npz ("" = shipped; "zero": standing stand-in for smoke runs)')
  ap.add_argument("--terrain", default="test")
  ap.add_argument("--envs", type=int, default=256)
  ap.add_argument("--replans", type=int, default=60, help="replan periods per run (1 s each under the presets' control_per_replan=50): the rollout budget")
  ap.add_argument("--risk_weight", default="4",
                  help="edge risk weight; a comma list runs one SuperEdge planner per weight "
                       "(named superedge_w<weight>; a single weight: superedge)")
  ap.add_argument("--block_threshold", default="0.5",
                  help="p above which an edge is blocked; a comma list sweeps it too (with --risk_weight: every pair, "
                       "named superedge[_w<weight>][_b<threshold>])")
  ap.add_argument("--hysteresis", default="0",
                  help="in [0, 1): the last plan's edges ahead cost (1 - h) times theirs, so that another route "
                       "is taken only where clearly cheaper; a comma list sweeps it too (suffix _h<h> where not 0)")
  ap.add_argument("--unobserved_p", type=float, default=0.0,
                  help="the fall probability an edge without enough points is costed at (0: its length, the "
                       "optimistic cost; e.g. the training data's failure rate)")
  ap.add_argument("--cost_offset", type=float, default=None,
                  help="regression models: the cost of a typical edge (default: the median of its training targets)")
  ap.add_argument("--cost_scale", type=float, default=None,
                  help="regression models: p = max(cost - cost_offset, 0) / cost_scale takes the place of the fall "
                       "probability (default: the 90th minus the 50th percentile of its training targets)")
  ap.add_argument("--seed", type=int, default=0)
  ap.add_argument("--out", default=None)
  ap.add_argument("--resume_dir", default=None,
                  help="write each planner's result (and each env chunk's) here as soon as it is done; a re-run skips those")
  ap.add_argument("--naive_from", action="append", default=[],
                  help="another --resume_dir (repeatable) whose naive results are taken where written under the same "
                       "settings (the naive planner reads no classifier); one written under others is passed over; with "
                       "--examples_dir, only one whose run wrote examples too (they are copied into this one's)")
  ap.add_argument("--config_from", default=None,
                  help="a run folder's config.json (or the folder): take its collection sections (lidar, memory, "
                       "edges, graph, tracker, fall, periods), i.e. the settings its classifier was trained under")
  ap.add_argument("--examples_dir", default=None,
                  help="also write the labelled examples of the edges each planner's robots planned (edge height "
                       "fields from their memory at plan time, labelled by their own walk) as a dataset per planner, "
                       "<dir>/<planner>/chunk_<env chunk>.npz: the edges a planner's routes lead over, to evaluate "
                       "classifiers on (experiments.evaluate --run=<study run> --test_path=<dir>/superedge --out=...)")
  ap.add_argument("--env_chunks", type=int, default=1,
                  help="run each planner's envs in this many chunks, one jitted call each (resumable one by one)")
  return ap


def written_with(out, argv) -> bool:
  """Whether the results file ``out`` (``--out``) was written by a run with the flags ``argv``
  (``--naive_from`` aside; the cost reading where ``argv`` leaves it to the checkpoint)."""
  if not Path(out).exists():
    return False
  saved, asked = json.loads(Path(out).read_text())["config"], vars(parser().parse_args(argv))
  return all(saved.get(k) == v for k, v in asked.items()
             if k != "naive_from" and not (k in ("cost_offset", "cost_scale") and v is None)
             and not (k in ("hysteresis", "unobserved_p") and k not in saved and float(v) == 0))


def config_of(a) -> NAV.NavigationConfig:
  """The study's config from parsed flags (``--out`` aside)."""
  flags = {k: v for k, v in vars(a).items() if k not in ("out", "risk_weight", "block_threshold", "hysteresis", "naive_from")}
  return NAV.NavigationConfig(**flags, naive_from=tuple(a.naive_from),
                              risk_weights=NAV.parse_numbers("--risk_weight", a.risk_weight),
                              block_thresholds=NAV.parse_numbers("--block_threshold", a.block_threshold),
                              hystereses=NAV.parse_numbers("--hysteresis", a.hysteresis))


def main(argv=None):
  a = parser().parse_args(argv)
  try:
    run = NAV.NavigationRun(config_of(a), policy_from_flag(a.policy or ""), log=lambda s: print(s, flush=True))
  except ValueError as e:
    raise SystemExit(str(e)) from None
  enable_compile_cache()
  info = print_device()
  rows = run.run()
  print("\n".join(NAV.fall_lines(rows)))
  if a.out:
    a.cost_offset, a.cost_scale = run.cfg.cost_offset, run.cfg.cost_scale
    with open(a.out, "w") as f:
      json.dump({"device": info, "config": vars(a), "results": rows}, f, indent=2)
    fig = Path(a.out).with_suffix(".png")
    nav_figures.navigation_figure(rows, fig, title=f"{a.terrain}: {a.envs} rollouts, {run.collect.rollout_timeout_s:g} s each")
    print(f"navigation figure: {fig}")


if __name__ == "__main__":
  main()
