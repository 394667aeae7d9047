"""Closed-loop navigation on held-out terrains: the naive planner against SuperEdge (the
trained classifier as lazy edge evaluator), same terrains, starts and goals.

  python -m experiments.navigate --classifier=runs/gpu/studies/all/checkpoints/cnn --envs=1024
  python -m experiments.navigate --classifier=... --envs=2 --replans=4 --policy=zero     # CPU smoke
  python -m experiments.navigate --classifier=... --terrain=nav_test --risk_weight=4,20   # a weight sweep
  python -m experiments.navigate --classifier=... --risk_weight=20 --block_threshold=0.5,0.1   # a threshold sweep

Both planners drive the same envs from the same keys; rollout 0 of every env (same terrain,
start and goal for both) is compared (with ``--env_chunks K`` the envs run in K jitted
calls of envs/K each, every finished chunk saved under ``--resume_dir``, so a killed run
resumes inside a planner): success (goal) rate, fall rate, time to goal and
walked length of successful rollouts, edges evaluated per replan against the graph's edge
count, and the planning time per replan of all envs (jitted, warm).
"""
import argparse
import dataclasses
import json
import os
import shutil
import time
from pathlib import Path

import jax
import numpy as np

from experiments.common import enable_compile_cache, policy_from_flag, print_device, write_json
from superedge_jax.rollout import collect as C
from superedge_jax.data import dataset as DS
from superedge_jax.navigation import edge_model
from superedge_jax.planning import risk as NV
from superedge_jax.rollout import env as RO
from superedge_jax.sim import terrain as T
from superedge_jax.classifier import train as TRN


def chunk_record(edges, rolls, end_tile=None) -> dict:
  """What the summary needs of one env chunk's run, as JSON-able lists: rollout 0 of every env
  (``end_tile``: the tile kind it ended on, see :func:`end_tiles`)."""
  valid = np.asarray(edges.valid)[..., 0] & (np.asarray(edges.rid)[..., 0] == 0)
  ev = np.asarray(edges.evaluations)[..., 0]
  rec = {"outcome": np.asarray(rolls.outcome)[:, 0].tolist(), "end_time": np.asarray(rolls.end_time)[:, 0].tolist(),
         "walked": np.asarray(rolls.walked)[:, 0].tolist(), "evaluations_sum": float(ev[valid].sum()),
         "evaluations_count": int(valid.sum())}
  if end_tile is not None:
    rec["end_tile"] = list(end_tile)
  return rec


def end_xy(samples) -> np.ndarray:
  """(envs, 2) base (x, y) at the last sample of every env's rollout 0 (where it fell, got
  stuck or reached its goal; where it is for a rollout still running)."""
  mask = np.asarray(samples.valid) & (np.asarray(samples.rid) == 0)
  if not mask.any(1).all():
    raise ValueError(f"rollout 0 has no sample in envs {np.flatnonzero(~mask.any(1)).tolist()}")
  last = mask.shape[1] - 1 - np.argmax(mask[:, ::-1], axis=1)
  return np.asarray(samples.xy)[np.arange(mask.shape[0]), last]


def end_tiles(dist, chunk_key, samples):
  """The family of the tile each env's rollout 0 ended on, for a distribution of one tiled
  ``mixture`` component (``nav_test``); None for any other distribution."""
  p = T.tiled_mixture(dist)
  if p is None:
    return None
  xy = end_xy(samples)
  keys = C.first_terrain_keys(chunk_key, xy.shape[0])
  grid = np.asarray(jax.vmap(lambda k: T.sample_tiles(k, dist))(keys))  # (envs, tiles, tiles)
  r, c = (np.asarray(v) for v in T.tile_of(xy, dist.size, grid.shape[1]))
  return np.asarray(p["families"])[grid[np.arange(xy.shape[0]), r, c]].tolist()


def outcomes_by_tile(outcome, tile) -> dict:
  """{tile kind: {outcome name: rollouts that ended so on a tile of that kind}}."""
  return {kind: {name: int(((outcome == code) & (tile == kind)).sum()) for code, name in enumerate(C.OUTCOMES)}
          for kind in dict.fromkeys(tile.tolist())}


def summarize(records, graph_edges: int) -> dict:
  out = np.concatenate([np.asarray(r["outcome"], np.int32) for r in records])
  t = np.concatenate([np.asarray(r["end_time"], np.float64) for r in records])
  w = np.concatenate([np.asarray(r["walked"], np.float64) for r in records])
  n_ev = sum(r["evaluations_count"] for r in records)
  ended = out != C.RUNNING
  goal = out == C.GOAL
  return {"rollouts": int(out.size), "ended": int(ended.sum()), "success_rate": float(goal.mean()),
          "fall_rate": float((out == C.FELL).mean()), "stuck_rate": float((out == C.STUCK).mean()),
          "timeout_or_running_rate": float(((out == C.TIMEOUT) | (out == C.RUNNING)).mean()),
          "time_to_goal_s": float(t[goal].mean()) if goal.any() else None,
          "path_length_m": float(w[goal].mean()) if goal.any() else None,
          "evaluations_per_replan": sum(r["evaluations_sum"] for r in records) / n_ev if n_ev else 0.0,
          "graph_edges": int(graph_edges),
          **({"outcomes_by_end_tile": outcomes_by_tile(out, np.concatenate([r["end_tile"] for r in records]))}
             if all("end_tile" in r for r in records) else {})}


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
             if k != "naive_from" and not (k in ("cost_offset", "cost_scale") and v is None))


def main(argv=None):
  a = parser().parse_args(argv)
  if a.env_chunks < 1 or a.envs % a.env_chunks:
    raise SystemExit(f"--env_chunks={a.env_chunks} must be >= 1 and divide --envs={a.envs}")
  weights, thresholds = _numbers("--risk_weight", a.risk_weight), _numbers("--block_threshold", a.block_threshold)
  for w in weights:  # the flags' values are checked before the checkpoint is read
    for t in thresholds:
      NV.NavConfig(risk_weight=w, block_threshold=t, cost_scale=1.0).validate()
  predict, tcfg, _ = TRN.load_classifier(a.classifier)
  a.cost_offset, a.cost_scale = cost_reading(a.classifier, tcfg.loss, a.cost_offset, a.cost_scale)
  navs = {}
  for w in weights:
    for t in thresholds:
      name = "superedge" + (f"_w{w:g}" if len(weights) > 1 else "") + (f"_b{t:g}" if len(thresholds) > 1 else "")
      navs[name] = NV.NavConfig(risk_weight=w, block_threshold=t, cost_scale=a.cost_scale,
                                cost_offset=a.cost_offset).validate()
  enable_compile_cache()
  info = print_device()
  policy = policy_from_flag(a.policy or "")
  cfg = collect_config(a)
  budget_s = cfg.rollout_timeout_s
  key = jax.random.key(a.seed)
  model = edge_model.classifier_edge_model(predict)
  planners = {"naive": {}, **{n: {"edge_model": model, "nav": nav} for n, nav in navs.items()}}

  collect_key = json.loads(json.dumps(dataclasses.asdict(cfg), default=str))

  def planner_of(name):  # "<planner>" or "<planner>.<env chunk>" (planner names may hold dots: superedge_b0.5)
    return name if name in planners else name.rsplit(".", 1)[0]

  def same(name):  # what a planner's results depend on: the collection settings, not the folder they came from
    c = {k: v for k, v in vars(a).items() if k not in ("out", "resume_dir", "risk_weight", "block_threshold",
                                                        "config_from", "naive_from", "examples_dir")}
    c["collect"] = collect_key
    planner = planner_of(name)
    if planner == "naive":  # the same with any classifier: its result can be copied between resume folders
      for k in SUPEREDGE_KEYS:
        c.pop(k, None)
    else:
      nav = planners[planner]["nav"]
      c.update(risk_weight=nav.risk_weight, block_threshold=nav.block_threshold)
    return c

  def is_naive(name):  # "naive" or one of its env chunks "naive.<c>"
    return planner_of(name) == "naive"

  def chunks_of(name):  # the env chunks a record covers: all of a planner's, or the one of "<planner>.<c>"
    return range(a.env_chunks) if name in planners else [int(name.rsplit(".", 1)[1])]

  def example_file(planner, i):  # env chunk i's examples of a planner (--examples_dir)
    return DS.chunk_file(Path(a.examples_dir) / planner, i)

  def has_examples(name):  # a record is taken only with its examples, where they are asked for
    if not a.examples_dir:
      return True
    return all(example_file(planner_of(name), i).exists() for i in chunks_of(name))

  def adopt_examples(name, other):  # a record taken from resume folder ``other``: copy its examples
    for i in chunks_of(name):         # from where its own run wrote them (named in its env chunk records)
      dst = example_file(planner_of(name), i)
      if dst.exists():
        continue
      part = other / f"{planner_of(name)}.{i}.json"
      if not part.exists():
        return False
      rec, saved = _saved_result(part, part.stem)
      src = rec.get("examples")
      if saved != same(part.stem) or not src or not Path(src).exists():
        return False
      dst.parent.mkdir(parents=True, exist_ok=True)
      shutil.copyfile(src, f"{dst}.tmp")
      os.replace(f"{dst}.tmp", dst)
      print(f"{name}: examples of env chunk {i} copied from {src}", flush=True)
    return True

  def run(name):
    kw = planners[name]
    planner = NV.superedge_planner(kw["edge_model"], cfg.edges, kw["nav"]) if kw else RO.naive_planner
    col = C.make_collector(policy, cfg, planner=planner)
    last = {}

    def run_part(part):  # env chunk c: its own keys (the same for both planners)
      c = int(part.rsplit(".", 1)[1])
      t0 = time.perf_counter()
      ck = key if a.env_chunks == 1 else jax.random.fold_in(key, c)
      edges, samples, rolls, last["state"] = jax.block_until_ready(col.run_chunk(ck))
      rec = chunk_record(edges, rolls, end_tiles(col.dist, ck, samples))
      if a.examples_dir:
        C.save_labelled(col, Path(a.examples_dir) / name, c, edges, samples, rolls)
        rec["examples"] = str(example_file(name, c).resolve())
      rec["wall_s"] = time.perf_counter() - t0
      print(f"{name} env chunk {c + 1}/{a.env_chunks}: {rec['wall_s']:.1f} s", flush=True)
      return rec

    parts = resumable_results([f"{name}.{c}" for c in range(a.env_chunks)], run_part, a.resume_dir, same,
                              a.naive_from, is_naive, complete=has_examples, adopt=adopt)
    r = summarize(list(parts.values()), col.graph.num_edges)
    r["wall_s_incl_compile"] = sum(p["wall_s"] for p in parts.values())
    if "state" not in last:  # every chunk was resumed: one more to time the planner on real states
      _, _, _, last["state"] = col.run_chunk(key)
    r["planning_s_per_replan_all_envs"] = _plan_time(col, last["state"], kw)
    r["planning_envs"] = cfg.num_envs  # the envs of one chunk: the batch the planning time is for
    print(name, json.dumps(r), flush=True)
    return r

  adopt = adopt_examples if a.examples_dir else None
  rows = resumable_results(list(planners), run, a.resume_dir, same, a.naive_from, is_naive, complete=has_examples,
                           adopt=adopt)
  n = rows["naive"]
  for name in navs:
    s = rows[name]
    ratio = f"x{s['fall_rate'] / n['fall_rate']:.2f}" if n["fall_rate"] > 0 else "(naive: no falls)"
    print(f"{name}: fall rate {n['fall_rate']:.3f} -> {s['fall_rate']:.3f} {ratio}, "
          f"success {n['success_rate']:.2f} -> {s['success_rate']:.2f}")
  if a.out:
    with open(a.out, "w") as f:
      json.dump({"device": info, "config": vars(a), "results": rows}, f, indent=2)
    from superedge_jax.navigation import figures as nav_figures
    fig = Path(a.out).with_suffix(".png")
    nav_figures.navigation_figure(rows, fig, title=f"{a.terrain}: {a.envs} rollouts, {budget_s:g} s each")
    print(f"navigation figure: {fig}")


# the flags that only the SuperEdge planners' results depend on (left out of the naive one's key)
SUPEREDGE_KEYS = ("classifier", "cost_offset", "cost_scale", "risk_weight", "block_threshold")


def cost_reading(checkpoint, loss: str, offset, scale):
  """(cost_offset, cost_scale) for NavConfig: (0, 0) for a classifier (whose flags must then
  be unset), else the flags or the defaults from the regression's training targets."""
  if loss != "mse":
    if offset is not None or scale is not None:
      raise SystemExit(f"--cost_offset / --cost_scale are for regression checkpoints; {checkpoint} is a {loss!r} "
                       f"classifier")
    return 0.0, 0.0
  q = json.loads((Path(checkpoint) / TRN.CONFIG_FILE).read_text())["extra"].get("target_quantiles")
  if q is None and (offset is None or scale is None):
    raise SystemExit(f"{checkpoint} holds no training-target quantiles (the "
                     f"'target_quantiles' field of its config.json 'extra'): retrain it with "
                     f"experiments.train_classifier, or give --cost_offset and --cost_scale")
  offset = q["q50"] if offset is None else offset
  scale = q["q90"] - q["q50"] if scale is None else scale
  if not scale > 0:
    raise SystemExit(f"--cost_scale must be > 0, got {scale} (from {checkpoint}'s training targets: {q})")
  return float(offset), float(scale)


def _numbers(flag, text) -> list:
  """A flag's comma list of numbers, or a SystemExit naming the flag and its value."""
  try:
    return [float(v) for v in str(text).split(",")]
  except ValueError:
    raise SystemExit(f"{flag}={text!r} must be a number or a comma list of numbers") from None


def collect_config(a) -> C.CollectConfig:
  """The navigation's collection config for parsed flags ``a``: the ``--config_from`` run's,
  one chunk of ``--replans`` replan periods per env chunk, each rollout given the whole chunk
  (``--replans`` times the run's own replan period: 1 s under the presets' 50 control steps,
  0.2 s under the tiny preset's 10)."""
  base = run_collect_config(a.config_from)
  return dataclasses.replace(base, num_envs=a.envs // a.env_chunks, terrain=a.terrain, replans_per_chunk=a.replans,
                             rollout_timeout_s=a.replans * C.replan_period_s(base))


def run_collect_config(path) -> C.CollectConfig:
  """The collection config of a main-job run (its ``config.json``, or the run folder), or the
  defaults when ``path`` is None."""
  if path is None:
    return C.CollectConfig()
  f = Path(path) / "config.json" if Path(path).is_dir() else Path(path)
  if not f.exists():
    raise FileNotFoundError(f"--config_from: {f} does not exist")
  try:
    c = json.loads(f.read_text())
  except json.JSONDecodeError as e:
    raise ValueError(f"--config_from: {f} is not JSON ({e})") from e
  if "collect" not in c:
    raise ValueError(f"--config_from: {f} has no 'collect' section (not a main-job config.json)")
  return C.config_from_dict(c)  # reads the collection sections only


def _saved_result(f, name):
  """(result, config) of a result file, or a ValueError naming it when it is unreadable."""
  try:
    saved = json.loads(f.read_text())
    return saved["result"], saved["config"]
  except (json.JSONDecodeError, KeyError, TypeError) as e:
    raise ValueError(f"navigation result {f} is corrupt ({e}); delete it to re-run {name!r}") from e


def resumable_results(names, run, resume_dir, config, shared_from=(), shared=lambda name: True, log=print,
                      complete=lambda name: True, adopt=None) -> dict:
  """``{name: run(name)}``, each result written atomically to ``resume_dir/<name>.json`` with
  its config (``config``: a dict, or ``config(name) -> dict``) as soon as it exists; names
  already there (for the same config) are loaded, not re-run. A file that is unreadable or
  from another config raises, naming it. A name with ``shared(name)`` missing there is taken
  from the first folder of ``shared_from`` holding it under the same config (and copied into
  ``resume_dir``); one there under another config is passed over, with a note. A name with
  ``complete(name)`` false (its other outputs are missing) is run again whatever is on disk,
  unless it is taken from a ``shared_from`` folder ``D`` and ``adopt(name, D)`` brings those
  outputs over (true once they are complete)."""
  out = {}
  d = Path(resume_dir) if resume_dir else None
  if d is not None:
    d.mkdir(parents=True, exist_ok=True)
  for name in names:
    cfg = config(name) if callable(config) else config
    f = d / f"{name}.json" if d is not None else None
    if f is not None and f.exists():
      result, saved_cfg = _saved_result(f, name)
      if saved_cfg != cfg:
        raise ValueError(f"navigation result {f} was written with another config; use another --resume_dir")
      if complete(name):
        out[name] = result
        continue
    for other in [Path(x) / f"{name}.json" for x in shared_from] if shared(name) else []:
      if other.exists():
        result, saved_cfg = _saved_result(other, name)
        if saved_cfg != cfg:
          log(f"{name}: {other} was written with another config; not taken")
        elif not (complete(name) or (adopt is not None and adopt(name, other.parent))):
          log(f"{name}: {other} has no outputs to take along; not taken")
        else:
          out[name] = result
          log(f"{name}: taken from {other} (written with the same config)")
          break
    if name not in out:
      out[name] = run(name)
    if f is not None:
      write_json(f, {"config": cfg, "result": out[name]})
  return out


def _plan_time(col, state, kw):
  """Warm wall-clock of one replan of all envs (the naive A* or the lazy SuperEdge planner)."""
  from superedge_jax.planning import graph as GR
  g = col.graph

  def one(s):
    xy = s.data.qpos[:2]
    p, _ = col.env.planner(g, s.memory, xy, s.data.qpos[2], GR.nearest_node(g, xy), s.goal, col.cfg.max_path_len)
    return p.cost

  f = jax.jit(jax.vmap(one))
  jax.block_until_ready(f(state))
  t0 = time.perf_counter()
  jax.block_until_ready(f(state))
  return time.perf_counter() - t0


if __name__ == "__main__":
  main()
